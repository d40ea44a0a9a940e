"""What the solver did between two frames: the frame attributes and the progress line."""

from ..io.frames import STAT_INTEGER, STAT_MAXIMA, STAT_MEANS

# frame attribute (io.frames' STAT_* names) <- the strategy's per-step counter (solvers'
# ``stats()``), as a mean over the frame's steps or as its largest value; a strategy
# without a counter gives 0
_COUNTER = {"density_error_mean": "compression_mean",
            "density_iterations_max": "density_iterations",
            "density_error_max": "compression_max"}
MEANS = {attr: _COUNTER.get(attr, attr) for attr in STAT_MEANS}
MAXIMA = {attr: _COUNTER.get(attr, attr) for attr in STAT_MAXIMA}
INTEGER = set(STAT_INTEGER)


class FrameStats:
    """The solver's figures between two frames: steps, mean dt, what bounded the step
    (the entry of the bounds table most steps took, Solver.bound), and the strategy's
    counters (iterations and density error with DFSPH): frame attributes and progress."""

    def __init__(self, solver):
        self.name = solver.scheme.name
        self.implicit = solver.elastic_solve is not None
        self.reset()

    def reset(self):
        self.steps, self.time = 0, 0.0
        self.sums = dict.fromkeys(MEANS, 0.0)
        self.maxima = {k: (0 if k in INTEGER else 0.0) for k in MAXIMA}
        self.bounds = {}

    def add(self, solver):
        s = solver.scheme.stats()
        self.steps += 1
        self.time += solver.dt
        self.bounds[solver.bound] = self.bounds.get(solver.bound, 0) + 1
        for attr, key in MEANS.items():
            self.sums[attr] += s.get(key, 0)
        for attr, key in MAXIMA.items():
            v = s.get(key, 0)
            self.maxima[attr] = max(self.maxima[attr], int(v) if attr in INTEGER else v)

    def attrs(self):
        n = max(self.steps, 1)
        out = {"solver": self.name, "steps_in_frame": self.steps, "dt_mean": self.time / n,
               "step_bound": max(self.bounds, key=self.bounds.get) if self.bounds else ""}
        out.update({k: v / n for k, v in self.sums.items()})
        out.update(self.maxima)
        return out

    def summary(self):
        """One short line for the progress bar."""
        a = self.attrs()
        line = f"dt {a['dt_mean']:.1e}s ({a['step_bound']})"
        if self.name != "dfsph":
            return line
        elastic = f" el {a['elastic_iterations']:.1f}" if self.implicit else ""
        return (f"{line} it {a['density_iterations']:.1f}/"
                f"{a['divergence_iterations']:.1f}/{a['viscosity_iterations']:.1f}{elastic} "
                f"err {100 * a['density_error_mean']:.3f}%")
