"""Checkpoints: the whole solver state, so that a killed or stopped run goes on where it
was instead of starting again from t = 0, and gives the frames an uninterrupted run would
have given, bit for bit.

A checkpoint sits next to its frame file, ``OUT.h5`` -> ``OUT.h5.ckpt``, and is an HDF5
file (format ``sphpipe-checkpoint``):

root attributes
    format, format_version, sphpipe_version, scene (the scene text), scale, overrides,
    frame (the next frame to compute; frames before it are in the frame file), mid_frame
    (True when written by a signal between two frames), time (s), step, dt (s).
/state
    position, velocity (N, 3) and temperature (N) in float64, in output order: the state
    readable by anyone (h5py, ParaView's HDF5 reader), not needed to resume.
/solver
    the Solver, the frame statistics and the loaded scene, pickled (uint8 bytes): every
    array of every effect as it was (float64, bonds with their reference vectors, plastic
    strain, rigid-body frames, emitter, release and heat bookkeeping, the solvers' warm
    starts), so that nothing can be left out. Unpickled with an allow-list: sphpipe's own
    classes, numpy arrays and paths, nothing else (a foreign pickle is refused, not run).

The file is written under a temporary name, flushed to disk and renamed over the last
one, so a kill at any moment leaves the previous checkpoint or the new one, whole.
"""

import io
import os
import pickle

import h5py
import numpy as np

from .. import __version__
from ..io.frames import os_error_text

FORMAT = "sphpipe-checkpoint"
FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be used (one line for the user)."""


def checkpoint_path(frames_path):
    """Where the checkpoint of frame file ``frames_path`` lives."""
    return f"{frames_path}.ckpt"


# what a checkpoint may name: sphpipe's classes, and what numpy arrays and paths need
_NUMPY = {("numpy", "dtype"), ("numpy", "ndarray"),
          ("numpy._core.multiarray", "scalar"), ("numpy.core.multiarray", "scalar"),
          ("numpy._core.multiarray", "_reconstruct"), ("numpy.core.multiarray", "_reconstruct"),
          ("numpy._core.numeric", "_frombuffer"), ("numpy.core.numeric", "_frombuffer")}
_OTHER = {("pathlib", "PosixPath"), ("pathlib", "WindowsPath"), ("pathlib", "PurePosixPath"),
          ("builtins", "set"), ("builtins", "frozenset"), ("builtins", "complex"),
          ("builtins", "slice"), ("collections", "OrderedDict")}


class _Unpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if (module, name) in _NUMPY or (module, name) in _OTHER:
            return super().find_class(module, name)
        if module == "sphpipe" or module.startswith("sphpipe."):
            obj = super().find_class(module, name)
            if isinstance(obj, type):
                return obj
        raise pickle.UnpicklingError(f"{module}.{name} is not allowed in a checkpoint")


def save(path, solver, stats, loaded, frame, mid_frame=False):
    """Write the checkpoint ``path`` atomically (temporary file, fsync, rename)."""
    st = solver.state
    blob = pickle.dumps({"solver": solver, "stats": stats, "loaded": loaded},
                        protocol=pickle.HIGHEST_PROTOCOL)
    tmp = f"{path}.tmp"
    try:
        with h5py.File(tmp, "w") as f:
            a = f.attrs
            a["format"] = FORMAT
            a["format_version"] = FORMAT_VERSION
            a["sphpipe_version"] = __version__
            a["scene"] = loaded.text
            a["scale"] = float(loaded.scale)
            a["overrides"] = "\n".join(loaded.overrides)
            a["frame"] = int(frame)
            a["mid_frame"] = bool(mid_frame)
            a["time"] = float(solver.time)
            a["step"] = int(solver.steps)
            a["dt"] = float(solver.dt)
            g = f.create_group("state")
            g.create_dataset("position", data=st.in_output_order("x"))
            g.create_dataset("velocity", data=st.in_output_order("v"))
            g.create_dataset("temperature", data=st.in_output_order("temperature"))
            f.create_dataset("solver", data=np.frombuffer(blob, dtype=np.uint8))
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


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
        raise CheckpointError(f"{path}: unreadable checkpoint ({os_error_text(e)})") from None
    if a.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a sphpipe checkpoint (root attribute format != "
                              f"'{FORMAT}')")
    if int(a.get("format_version", -1)) != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format_version {a.get('format_version')}, "
                              f"this sphpipe reads {FORMAT_VERSION}")
    if str(a.get("sphpipe_version")) != __version__:
        raise CheckpointError(f"{path}: written by sphpipe {a.get('sphpipe_version')}, this is "
                              f"{__version__}; a resumed run must use the same version "
                              "(simulate again without --resume)")
    return a


def matches(attrs, loaded):
    """Whether the checkpoint (its attributes) was made from the same scene text, scale
    and overrides as ``loaded``."""
    return (str(attrs.get("scene")) == loaded.text
            and float(attrs.get("scale")) == float(loaded.scale)
            and str(attrs.get("overrides")) == "\n".join(loaded.overrides))


def load(path):
    """(solver, stats, loaded, frame, mid_frame) from checkpoint ``path``."""
    a = read_attrs(path)
    try:
        with h5py.File(path, "r") as f:
            blob = f["solver"][()].tobytes()
        d = _Unpickler(io.BytesIO(blob)).load()
        solver, stats, loaded = d["solver"], d["stats"], d["loaded"]
    except (OSError, KeyError, TypeError, EOFError, pickle.UnpicklingError,
            AttributeError, ImportError) as e:
        why = " ".join(str(e).split())[:120]
        raise CheckpointError(f"{path}: damaged checkpoint ({why})") from None
    return solver, stats, loaded, int(a["frame"]), bool(a["mid_frame"])


def remove(path):
    """Delete checkpoint ``path`` (and a leftover temporary) if present."""
    for p in (path, f"{path}.tmp"):
        if os.path.exists(p):
            os.remove(p)
