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


def simulate(loaded, out_path, progress=None):
    """Simulate ``loaded`` (a LoadedScene) and write the frame file ``out_path``.

    Parameters
    ----------
    progress : callable(frames_written, total_frames, sim_time, steps_per_s) or None,
        called after every frame.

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
        writer.write(0.0, 0, 0.0, frame_data(solver))
        if progress:
            progress(1, n_frames, 0.0, 0.0)
        for k in range(1, n_frames):
            try:
                solver.advance_to(k / sim.fps)
            except BlowUp as e:
                error = (f"blow-up while computing frame {k} at step {solver.steps} "
                         f"(t = {solver.time:.5g} s): {e}; frames 0..{k - 1} are kept in {out_path}")
                break
            writer.write(solver.time, solver.steps, solver.dt, frame_data(solver))
            if progress:
                el = _time.perf_counter() - t0
                progress(k + 1, n_frames, solver.time, solver.steps / el if el > 0 else 0.0)
        if error is None:
            writer.finish()
    # ParaView's index of the particle time series (also after a blow-up: it lists the
    # frames that were written)
    write_xdmf(out_path)
    return RunResult(path=str(out_path), frames=writer.count, steps=solver.steps,
                     time=solver.time, particles=state.n,
                     wall_seconds=_time.perf_counter() - t0, error=error,
                     escaped=solver.fixed)
