"""What the solver did between two frames: the frame attributes and the progress line."""


class FrameStats:
    """The solver's figures between two frames: steps, mean dt, what bounded the step,
    and with DFSPH the iterations and the density error (frame attributes, progress)."""

    def __init__(self, solver):
        self.name = solver.scheme.name
        self.implicit = solver.elastic_solve is not None
        self.reset()

    def reset(self):
        self.steps, self.time = 0, 0.0
        self.it = self.itv = self.itw = self.ite = 0.0
        self.it_max = 0
        self.err_sum, self.err_max = 0.0, 0.0
        self.bounds = {}

    def add(self, solver):
        s = solver.scheme.stats()
        self.steps += 1
        self.time += solver.dt
        bound = s.get("bound", "sound")
        self.bounds[bound] = self.bounds.get(bound, 0) + 1
        if s:
            self.it += s.get("density_iterations", 0)
            self.itv += s.get("divergence_iterations", 0)
            self.itw += s.get("viscosity_iterations", 0)
            self.ite += s.get("elastic_iterations", 0)
            self.it_max = max(self.it_max, int(s.get("density_iterations", 0)))
            self.err_sum += s.get("compression_mean", 0.0)
            self.err_max = max(self.err_max, s.get("compression_max", 0.0))

    def attrs(self):
        n = max(self.steps, 1)
        return {"solver": self.name, "steps_in_frame": self.steps, "dt_mean": self.time / n,
                "step_bound": max(self.bounds, key=self.bounds.get) if self.bounds else "",
                "density_iterations": self.it / n, "divergence_iterations": self.itv / n,
                "viscosity_iterations": self.itw / n, "elastic_iterations": self.ite / n,
                "density_iterations_max": self.it_max, "density_error_mean": self.err_sum / n,
                "density_error_max": self.err_max}

    def summary(self):
        """One short line for the progress bar."""
        a = self.attrs()
        if self.name != "dfsph":
            return f"dt {a['dt_mean']:.1e}s"
        elastic = f" el {a['elastic_iterations']:.1f}" if self.implicit else ""
        return (f"dt {a['dt_mean']:.1e}s ({a['step_bound']}) it {a['density_iterations']:.1f}/"
                f"{a['divergence_iterations']:.1f}/{a['viscosity_iterations']:.1f}{elastic} "
                f"err {100 * a['density_error_mean']:.3f}%")
