"""Checkpoints: the whole solver state, so that a killed or stopped run goes on where it
was instead of starting again from t = 0, and gives the frames an uninterrupted run would
have given, bit for bit.

A checkpoint sits next to its frame file, ``OUT.h5`` -> ``OUT.h5.ckpt``, and is a plain
HDF5 file (format ``sphpipe-checkpoint``, version 2): nothing in it is pickled, and
reading it executes nothing it names.

root attributes
    format, format_version, sphpipe_version (of the writer), scene (the scene text),
    scene_path, scale, overrides, frame (the next frame to compute; frames before it are
    in the frame file), mid_frame (True when written by a signal between two frames),
    time (s), step, dt (s), particle_arrays (JSON: the path of every per-particle dataset
    under /solver with its index space, "solver" (the cell-sorted order of
    /solver/state, whose ``pid`` maps it to particle ids) or "pid", and its kind, "state",
    "table", "scratch" or "index": sim/registry.py).
/state
    position, velocity (N, 3) and temperature (N) in float64, in output order: the state
    at a glance, not needed to resume.
/solver, /stats
    the solver and the frame statistics as object trees (sphpipe/io/tree.py): every array
    of every effect as a dataset named by the effect and the attribute, e.g.
    ``/solver/state/x`` (the registered particle arrays, solver order),
    ``/solver/bodies/bonds/x0`` (the bonds' reference vectors), ``/solver/rigid/quat``,
    ``/solver/heat/pending``, ``/solver/scheme/...`` (the pressure solver's warm starts).

Resuming builds the solver afresh from the stored scene (the frozen model is never
stored) and reads every stored value into it by name. A checkpoint that lacks a name the
solver has (written by a version without it), holds an array of another dtype, or names a
class that is not part of a sphpipe solver, is refused with one line. A checkpoint of
another sphpipe version resumes when it holds the same names.

The file is written under a temporary name, flushed to disk and renamed over the last
one, so a kill at any moment leaves the previous checkpoint or the new one, whole.
"""

import json
import os

import h5py

from ..identity import run_key, same_scene, stored_run_key
from ..io import tree
from ..io.atomic import atomic_path, partial_path
from ..io.frames import open_error_reason
from ..scene.load import SceneError, load_scene_text
from .frame_stats import FrameStats
from . import registry
from .model import build
from .neighbours.pair_list import NeighbourList
from .solids.stretch_system import Factor
from .solver import Solver

FORMAT = "sphpipe-checkpoint"
FORMAT_VERSION = 2


class CheckpointError(ValueError):
    """A checkpoint that cannot be used (one line for the user)."""


def checkpoint_path(frames_path):
    """Where the checkpoint of frame file ``frames_path`` lives."""
    return f"{frames_path}.ckpt"


def save(path, solver, stats, loaded, frame, mid_frame=False):
    """Write the checkpoint ``path`` atomically (temporary file, fsync, rename)."""
    st = solver.state
    with atomic_path(path, fsync=True) as tmp:
        with h5py.File(tmp, "w") as f:
            a = f.attrs
            a["format"] = FORMAT
            a["format_version"] = FORMAT_VERSION
            a.update(run_key(loaded))  # scene, scale, overrides, sphpipe_version
            a["scene_path"] = str(loaded.path)
            a["frame"] = int(frame)
            a["mid_frame"] = bool(mid_frame)
            a["time"] = float(solver.time)
            a["step"] = int(solver.steps)
            a["dt"] = float(solver.dt)
            g = f.create_group("state")
            g.create_dataset("position", data=st.in_output_order("x"))
            g.create_dataset("velocity", data=st.in_output_order("v"))
            g.create_dataset("temperature", data=st.in_output_order("temperature"))
            tree.write(f, "solver", solver)
            tree.write(f, "stats", stats)
            # which of those datasets are per-particle, in which order (sim/registry.py)
            a["particle_arrays"] = json.dumps(registry.listing(solver, st.n, "/solver"))


def read_attrs(path):
    """The root attributes of checkpoint ``path`` as a dict (CheckpointError if it is
    missing or not one)."""
    if not os.path.exists(path):
        raise CheckpointError(f"{path}: no checkpoint (the run wrote none yet: it saves one "
                              "every simulation.checkpoint_every frames and when stopped)")
    try:
        with h5py.File(path, "r") as f:
            a = dict(f.attrs)
    except OSError as e:
        why = open_error_reason(e)
        # cut short or not HDF5, it cannot be used: the run starts over (a locked or
        # forbidden one may be whole)
        again = "" if why.startswith(("locked", "permission")) else \
            "; simulate again without --resume"
        raise CheckpointError(f"{path}: unreadable checkpoint: {why}{again}") from None
    if a.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a sphpipe checkpoint (root attribute format != "
                              f"'{FORMAT}')")
    try:
        version = int(a.get("format_version", -1))
    except (TypeError, ValueError):  # a damaged or hand-edited attribute: no version we read
        version = None
    if version != FORMAT_VERSION:
        older = " (a pickle of the solver, which this version does not read)" \
            if version == 1 else ""
        raise CheckpointError(f"{path}: checkpoint format_version {a.get('format_version')}"
                              f"{older}, this sphpipe reads {FORMAT_VERSION}; simulate again "
                              "without --resume")
    return a


def matches(attrs, loaded):
    """Whether the checkpoint (its attributes) was made from the same scene text, scale
    and overrides as ``loaded`` (identity.same_scene: the version may differ)."""
    return same_scene(stored_run_key(attrs), run_key(loaded))


def load(path):
    """(solver, stats, loaded, frame, mid_frame) from checkpoint ``path``: the solver is
    built afresh from the stored scene, then every stored array and number is read into
    it by name."""
    a = read_attrs(path)
    try:
        text, where = str(a["scene"]), str(a.get("scene_path", "scene.toml"))
        overrides = tuple(o for o in str(a["overrides"]).split("\n") if o)
        scale = float(a["scale"])
        frame, mid_frame = int(a["frame"]), bool(a["mid_frame"])
    except (KeyError, ValueError, TypeError) as e:
        raise CheckpointError(f"{path}: damaged checkpoint (root attribute {e})") from None
    try:
        loaded = load_scene_text(text, where, scale, overrides)
        model, state, bx = build(loaded)
    except SceneError as e:
        raise CheckpointError(f"{path}: its scene no longer builds: {e}") from None
    fresh = Solver(model, state, bx)
    fresh_stats = FrameStats(fresh)
    allowed = tree.classes_in([fresh, fresh_stats])
    # built on demand by a step (a time step's pair list, the stretch factors of
    # corotated elasticity)
    for cls in (NeighbourList, Factor):
        allowed[tree.class_name(cls)] = cls
    try:
        with h5py.File(path, "r") as f:
            solver = tree.read_into(f, "solver", fresh, allowed)
            stats = tree.read_into(f, "stats", fresh_stats, allowed)
    except tree.TreeError as e:
        raise CheckpointError(f"{path}: cannot resume from this checkpoint: {e}") from None
    except (OSError, KeyError, TypeError, ValueError) as e:
        why = " ".join(str(e).split())[:120]
        raise CheckpointError(f"{path}: damaged checkpoint ({why})") from None
    return solver, stats, loaded, frame, mid_frame


def remove(path):
    """Delete checkpoint ``path`` (and a leftover temporary) if present."""
    for p in (path, partial_path(path)):
        if os.path.exists(p):
            os.remove(p)
