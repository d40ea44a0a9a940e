"""Run a loaded scene to completion, writing frames as it goes."""

import dataclasses
import math
import time as _time

from ..io.frames import FrameWriter
from ..io.xdmf import write_xdmf
from .model import build
from .solver import BlowUp, Solver


@dataclasses.dataclass
class RunResult:
    """What a run did. ``error`` is None for a complete run, else the blow-up message."""

    path: str
    frames: int
    steps: int
    time: float
    particles: int
    wall_seconds: float
    error: str | None = None
    escaped: int = 0


def frame_data(solver):
    """The per-frame datasets of the contract, in output (pid) order."""
    st = solver.state
    return solver.emitters.patch_output({
        "position": st.in_output_order("x"),
        "velocity": st.in_output_order("v"),
        "density": st.in_output_order("rho"),
        "pressure": st.in_output_order("p"),
        "temperature": st.in_output_order("temperature"),
        "phase": st.in_output_order("phase"),
        "object_id": st.in_output_order("object_id"),
        "body_id": st.in_output_order("body_id"),
        "strain": solver.elastic.strain.copy(),
        "bodies": solver.elastic.rigid.frame_data(solver.elastic.body),
    })


class FrameStats:
    """The solver's figures between two frames: steps, mean dt, what bounded the step,
    and with DFSPH the iterations and the density error (frame attributes, progress)."""

    def __init__(self, solver):
        self.name = solver.scheme.name
        self.reset()

    def reset(self):
        self.steps, self.time = 0, 0.0
        self.it = self.itv = self.itw = 0.0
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
            self.it_max = max(self.it_max, int(s.get("density_iterations", 0)))
            self.err_sum += s.get("compression_mean", 0.0)
            self.err_max = max(self.err_max, s.get("compression_max", 0.0))

    def attrs(self):
        n = max(self.steps, 1)
        return {"solver": self.name, "steps_in_frame": self.steps, "dt_mean": self.time / n,
                "step_bound": max(self.bounds, key=self.bounds.get) if self.bounds else "",
                "density_iterations": self.it / n, "divergence_iterations": self.itv / n,
                "viscosity_iterations": self.itw / n,
                "density_iterations_max": self.it_max, "density_error_mean": self.err_sum / n,
                "density_error_max": self.err_max}

    def summary(self):
        """One short line for the progress bar."""
        a = self.attrs()
        if self.name != "dfsph":
            return f"dt {a['dt_mean']:.1e}s"
        return (f"dt {a['dt_mean']:.1e}s ({a['step_bound']}) it {a['density_iterations']:.1f}/"
                f"{a['divergence_iterations']:.1f}/{a['viscosity_iterations']:.1f} "
                f"err {100 * a['density_error_mean']:.3f}%")


def simulate(loaded, out_path, progress=None):
    """Simulate ``loaded`` (a LoadedScene) and write the frame file ``out_path``.

    Parameters
    ----------
    progress : callable(frames_written, total_frames, sim_time, steps_per_s, info) or
        None, called after every frame; ``info`` is FrameStats.summary() (iterations,
        error, what bounds the step).

    Returns
    -------
    RunResult; on a blow-up its ``error`` names the frame and step, and the file
    keeps every frame finished before it (``complete`` stays False).
    """
    model, state, bx = build(loaded)
    solver = Solver(model, state, bx)
    sim = loaded.scene.simulation
    n_frames = int(math.floor(sim.duration * sim.fps + 1e-9)) + 1
    t0 = _time.perf_counter()
    error = None
    with FrameWriter(out_path, loaded, model, state.in_output_order("mass"),
                     state.in_output_order("material"), bx) as writer:
        solver.prime()
        stats = FrameStats(solver)
        writer.write(0.0, 0, 0.0, frame_data(solver), stats.attrs())
        if progress:
            progress(1, n_frames, 0.0, 0.0, "")
        for k in range(1, n_frames):
            stats.reset()
            try:
                solver.advance_to(k / sim.fps, on_step=stats.add)
            except BlowUp as e:
                error = (f"blow-up while computing frame {k} at step {solver.steps} "
                         f"(t = {solver.time:.5g} s): {e}; frames 0..{k - 1} are kept in {out_path}")
                break
            writer.write(solver.time, solver.steps, solver.dt, frame_data(solver),
                         stats.attrs())
            if progress:
                el = _time.perf_counter() - t0
                progress(k + 1, n_frames, solver.time, solver.steps / el if el > 0 else 0.0,
                         stats.summary())
        if error is None:
            writer.finish()
    # ParaView's index of the particle time series (also after a blow-up: it lists the
    # frames that were written)
    write_xdmf(out_path)
    return RunResult(path=str(out_path), frames=writer.count, steps=solver.steps,
                     time=solver.time, particles=state.n,
                     wall_seconds=_time.perf_counter() - t0, error=error,
                     escaped=solver.fixed)
