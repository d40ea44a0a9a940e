"""Run a loaded scene to completion (or on from its checkpoint), writing frames as it goes."""

import dataclasses
import os
import time as _time

from ..io.frames import FRAME_SOURCES, FormatError, FrameWriter, os_error_text
from . import registry
from . import checkpoint
from ..io.xdmf import write_xdmf
from .frame_stats import FrameStats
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
    interrupted: int | None = None   # the signal that stopped the run (a checkpoint is kept)
    resumed_from: int | None = None  # the first frame this call computed, when resumed
    total_frames: int = 0


def frame_data(solver):
    """The per-frame datasets of the contract (io/frames.FRAME_SOURCES), in output (pid)
    order, and the rigid bodies' group."""
    data, st = {}, solver.state
    for name, (owner, attr) in FRAME_SOURCES.items():
        obj = st if owner == "state" else getattr(solver.effects, owner)
        # reordered by the index space the array is registered in (sim/registry.py)
        data[name] = registry.in_output_order(st, obj, attr, getattr(obj, attr))
    data["bodies"] = solver.rigid.frame_data(data["body_id"])
    return solver.emitters.patch_output(data)


def _frame_attrs(stats, begun):
    """A frame's attributes: the solver's figures (FrameStats) and ``wall_seconds``, the
    wall-clock seconds from ``begun`` (the start of the frame's computation) until its data
    is gathered, writing excluded (docs/frames.md). The checkpoint holds no clock: a frame
    a stop interrupted counts the seconds after the resume only."""
    return {**stats.attrs(), "wall_seconds": _time.perf_counter() - begun}


class _Stopped(Exception):
    """Raised between two steps when ``stop()`` asks the run to stop (its signal)."""

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum


def simulate(loaded, out_path, progress=None, stop=None, resume=False):
    """Simulate ``loaded`` (a LoadedScene) and write the frame file ``out_path``.

    Parameters
    ----------
    progress : callable(frames_written, total_frames, sim_time, steps_per_s, info) or
        None, called after every frame; ``info`` is FrameStats.summary() (iterations,
        error, what bounds the step).
    stop : callable() -> int or None, asked after every step; a true value (the signal
        number) ends the run there: a checkpoint is written and the result's
        ``interrupted`` holds the value.
    resume : go on from the checkpoint next to ``out_path`` (sim/checkpoint.py) instead of
        starting at t = 0; ``loaded`` may then be None (the checkpoint holds the scene),
        else it must be the scene the checkpoint was made from.

    Returns
    -------
    RunResult; on a blow-up its ``error`` names the frame and step, and the file
    keeps every frame finished before it (``complete`` stays False). A checkpoint is
    written every ``simulation.checkpoint_every`` frames and when stopped, and removed
    when the run completes.
    """
    ckpt = checkpoint.checkpoint_path(out_path)
    if resume:
        attrs = checkpoint.read_attrs(ckpt)
        if loaded is not None and not checkpoint.matches(attrs, loaded):
            raise checkpoint.CheckpointError(
                f"{ckpt}: made from another scene text, scale or --set than the one given; "
                "simulate again without --resume to start over")
        solver, stats, loaded, k0, mid = checkpoint.load(ckpt)
        writer = FrameWriter.reopen(out_path, k0)
    else:
        model, state, bx = build(loaded)
        solver = Solver(model, state, bx)
        # nothing is created on disk before the build has passed
        parent = os.path.dirname(os.path.abspath(out_path))
        try:
            os.makedirs(parent, exist_ok=True)
        except OSError as e:
            raise FormatError(f"{out_path}: cannot create the output folder "
                              f"({os_error_text(e)})") from None
        writer = FrameWriter(out_path, loaded, model, state.in_output_order("mass"),
                             state.in_output_order("material"), bx)
        checkpoint.remove(ckpt)  # an earlier run's
    sim = loaded.scene.simulation
    n_frames = sim.frame_count
    t0 = _time.perf_counter()
    steps0 = solver.steps
    error = interrupted = None

    def on_step(s):
        stats.add(s)
        if stop is not None:
            signum = stop()
            if signum:
                raise _Stopped(signum)

    with writer:
        if not resume:
            solver.prime()
            stats = FrameStats(solver)
            data = frame_data(solver)
            writer.write(0.0, 0, 0.0, data, _frame_attrs(stats, t0))
            k0, mid = 1, False
        if progress:
            progress(k0, n_frames, solver.time, 0.0, "")
        for k in range(k0, n_frames):
            begun = _time.perf_counter()  # this frame's wall_seconds count from here
            if not mid:
                stats.reset()
            mid = False
            try:
                solver.advance_to(k / sim.fps, on_step=on_step)
            except BlowUp as e:
                error = (f"blow-up while computing frame {k} at step {solver.steps} "
                         f"(t = {solver.time:.5g} s): {e}; frames 0..{k - 1} are kept in {out_path}")
                break
            except _Stopped as e:
                try:
                    checkpoint.save(ckpt, solver, stats, loaded, k, mid_frame=True)
                except OSError as e2:
                    raise FormatError(f"{ckpt}: cannot write the checkpoint "
                                      f"({os_error_text(e2)})") from None
                interrupted = e.signum
                break
            try:
                data = frame_data(solver)
                writer.write(solver.time, solver.steps, solver.dt, data,
                             _frame_attrs(stats, begun))
                if sim.checkpoint_every and k % sim.checkpoint_every == 0 and k < n_frames - 1:
                    checkpoint.save(ckpt, solver, stats, loaded, k + 1)
            except OSError as e:  # a full disk, a vanished folder
                raise FormatError(f"{out_path}: cannot write frame {k} ({os_error_text(e)}); "
                                  f"frames 0..{writer.count - 1} are kept") from None
            if progress:
                el = _time.perf_counter() - t0
                progress(k + 1, n_frames, solver.time,
                         (solver.steps - steps0) / el if el > 0 else 0.0, stats.summary())
        if error is None and interrupted is None:
            writer.finish()
            checkpoint.remove(ckpt)
    # ParaView's index of the particle time series (also after a blow-up or a stop: it
    # lists the frames that were written)
    write_xdmf(out_path)
    return RunResult(path=str(out_path), frames=writer.count, steps=solver.steps,
                     time=solver.time, particles=solver.state.n,
                     wall_seconds=_time.perf_counter() - t0, error=error,
                     escaped=solver.fixed, interrupted=interrupted,
                     resumed_from=k0 if resume else None, total_frames=n_frames)
