"""The HDF5 frame file: one file per run, one group per output frame.

Contract (later stages and outside tools rely on it; add, never change):

root attributes
    format = "sphpipe-frames", format_version, sphpipe_version, scene (the scene
    file's full text), scene_name, particle_spacing (m), smoothing_radius (m),
    units = "SI", scale, overrides, complete (True only after the last frame).
/frames/NNNNNN (six digits, from 000000)
    attributes time (s), step, dt (s);
    datasets position (N,3), velocity (N,3), density (N), pressure (N),
    temperature (N), phase (N, int8: 0 liquid, 1 elastic, 2 rigid, 3 boundary,
    4 waiting in an emitter: not yet in the scene, shown at its outlet),
    object_id (N, int32), body_id (N, int32, -1 for liquid), strain (N, von Mises
    equivalent Green strain of elastic particles, 0 elsewhere).
/boundary
    static wall particles, stored once: position (Nb,3), phase (Nb, int8 = 3).
/particles
    per-particle constants: mass (N, kg), material (N, int32 index into the root
    attribute material_names).

Per-frame float data are stored as float32 (7 significant digits are ample for
output and halve the file); the solver itself runs in float64, and the constants in
/particles (mass) and the root attributes stay float64. Root attributes also hold
scene_file, container_min, container_max (m) and material_names. A frame group is created, filled
and flushed before the next one starts, so a run that stops early leaves a valid
file holding every finished frame, with ``complete = False``.
"""

import re

import h5py
import numpy as np

from .. import __version__
from ..identity import run_key
from ..phases import Phase

FORMAT = "sphpipe-frames"
FORMAT_VERSION = 2  # 2: phase 4 (waiting in an emitter)
# the per-particle datasets of a frame, in output (pid) order, and where each comes from
# in the solver: (owner, attribute), the owner "state" or an effect by name
# (Solver.effects), the attribute an array registered in either index space
# (sim/registry.py); sim/run.frame_data reads this table and reorders each by its
# registered order, docs/frames.md documents every entry (tests/test_frames.py)
FRAME_SOURCES = {"position": ("state", "x"), "velocity": ("state", "v"),
                 "density": ("state", "rho"), "pressure": ("state", "p"),
                 "temperature": ("state", "temperature"), "phase": ("state", "phase"),
                 "object_id": ("state", "object_id"), "body_id": ("state", "body_id"),
                 "strain": ("elastic", "strain")}
FRAME_FIELDS = tuple(FRAME_SOURCES)
# phase code of particles still waiting in an emitter (sim/fluid/emitter.py); readers skip them
PHASE_WAITING = Phase.WAITING
# the solver's figures a frame records as attributes (docs/frames.md): averaged over the
# frame's steps, and the largest value over them (integers where named); sim/frame_stats.py
# writes them, io/summary.py reads them back
STAT_MEANS = ("density_iterations", "divergence_iterations", "viscosity_iterations",
              "elastic_iterations", "density_error_mean")
STAT_MAXIMA = ("density_iterations_max", "density_error_max")
STAT_INTEGER = ("density_iterations_max",)
# per rigid body, in /frames/NNNNNN/bodies/ (only in frames that have rigid bodies)
BODY_FIELDS = ("body_id", "mass", "center_of_mass", "orientation", "velocity",
               "angular_velocity", "angular_momentum", "kinematic")


class FormatError(ValueError):
    """The file is not a sphpipe frame file (one line for the user)."""


VERTEX_INDEX = "vertex_index"


class FrameWriter:
    """Writes a frame file incrementally. Use as a context manager."""

    def __init__(self, path, loaded, model, mass, material, boundary_x):
        self.path = path
        try:
            self.f = h5py.File(path, "w")
        except OSError as e:
            raise FormatError(f"{path}: cannot create the frame file ({os_error_text(e)})") from None
        a = self.f.attrs
        a["format"] = FORMAT
        a["format_version"] = FORMAT_VERSION
        a.update(run_key(loaded))  # scene, scale, overrides, sphpipe_version
        a["scene_name"] = loaded.scene.name
        a["scene_file"] = str(loaded.path)
        a["particle_spacing"] = model.spacing
        a["smoothing_radius"] = model.h
        a["units"] = "SI"
        a["material_names"] = np.array(model.materials.names, dtype=h5py.string_dtype())
        a["container_min"] = model.lo
        a["container_max"] = model.hi
        a["complete"] = False
        b = self.f.create_group("boundary")
        b.create_dataset("position", data=boundary_x.astype(np.float32))
        b.create_dataset("phase", data=np.full(len(boundary_x), Phase.BOUNDARY, dtype=np.int8))
        p = self.f.create_group("particles")
        p.create_dataset("mass", data=mass)
        p.create_dataset("material", data=material.astype(np.int32))
        # 0..N-1: the vertex cells of the .xdmf index (ParaView's default Xdmf3 reader makes
        # no cell of a Polyvertex topology without its connectivity: 0 cells, nothing drawn)
        for group, n in ((b, len(boundary_x)), (p, len(mass))):
            group.create_dataset(VERTEX_INDEX, data=np.arange(n, dtype=np.int32))
        self.frames = self.f.create_group("frames")
        self.count = 0
        self.f.flush()

    @classmethod
    def reopen(cls, path, count):
        """Reopen the frame file ``path`` to go on after its first ``count`` frames (a
        resumed run): later frames, written after the checkpoint, are dropped (the run
        computes them again, the same bit for bit)."""
        self = cls.__new__(cls)
        self.path = path
        try:
            self.f = h5py.File(path, "r+")
        except OSError as e:
            raise FormatError(f"{path}: cannot reopen the frame file to resume "
                              f"({os_error_text(e)})") from None
        if self.f.attrs.get("format") != FORMAT or "frames" not in self.f:
            self.f.close()
            raise FormatError(f"{path}: not a sphpipe frame file (root attribute format != "
                              f"'{FORMAT}')")
        self.frames = self.f["frames"]
        have = frame_names(self.f)
        if len(have) < count or have[:count] != [f"{k:06d}" for k in range(count)]:
            self.f.close()
            raise FormatError(f"{path}: holds {len(have)} frames, the checkpoint needs "
                              f"frames 0..{count - 1}; simulate again without --resume")
        for name in have[count:]:
            del self.frames[name]
        self.f.attrs["complete"] = False
        self.count = count
        self.f.flush()
        return self

    def write(self, time, step, dt, data, attrs=None):
        """Append one frame; ``data`` maps every name in FRAME_FIELDS to an array,
        ``attrs`` (optional) holds the solver's figures for the frame (docs/frames.md)."""
        g = self.frames.create_group(f"{self.count:06d}")
        g.attrs["time"] = float(time)
        g.attrs["step"] = int(step)
        g.attrs["dt"] = float(dt)
        for key, value in (attrs or {}).items():
            g.attrs[key] = value
        for name in FRAME_FIELDS:
            arr = np.asarray(data[name])
            if arr.dtype.kind == "f":
                arr = arr.astype(np.float32)
            g.create_dataset(name, data=arr)
        bodies = data.get("bodies")
        if bodies is not None and len(bodies["mass"]):
            # rigid bodies, in float64: a body's orientation and momenta are its state
            bg = g.create_group("bodies")
            for name in BODY_FIELDS:
                bg.create_dataset(name, data=np.asarray(bodies[name]))
        self.count += 1
        self.f.flush()

    def finish(self):
        self.f.attrs["complete"] = True
        self.f.flush()

    def close(self):
        if self.f.id.valid:
            self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# what open_frames requires of a file unless told less: the groups every command reads
NEEDS_FILE = ("frames", "particles/mass", "boundary/position")


def open_frames(path, needs=NEEDS_FILE):
    """Open a frame file for reading; raises FormatError with one line if it is not one.
    ``needs``: the groups and datasets the file must hold (default NEEDS_FILE; a reader
    that uses less, as reconstruct, which needs ("frames",), passes what it reads)."""
    import os

    if os.path.isdir(path):
        raise FormatError(f"{path}: is a folder, not a frame file (HDF5)")
    try:
        f = h5py.File(path, "r")
    except FileNotFoundError:
        raise FormatError(f"{path}: no such file") from None
    except OSError as e:
        raise FormatError(f"{path}: {open_error_reason(e)}") from None
    if f.attrs.get("format") != FORMAT:
        f.close()
        raise FormatError(f"{path}: not a sphpipe frame file (root attribute format != '{FORMAT}')")
    version = f.attrs.get("format_version")
    if not isinstance(version, (int, np.integer)) or version > FORMAT_VERSION:
        f.close()
        raise FormatError(f"{path}: frame file format_version {version}, newer than this "
                          f"sphpipe ({__version__}) reads (up to {FORMAT_VERSION}); upgrade sphpipe")
    missing = [k for k in needs if k not in f]
    if missing:
        f.close()
        raise FormatError(f"{path}: damaged frame file: no {missing[0]}")
    return f


def os_error_text(e):
    """The cause of an OSError (h5py's or the system's) in a few words on one line."""
    text = " ".join(str(e).split())
    m = re.search(r"error message = '([^']*)'", text)
    if m:
        return m.group(1)
    if getattr(e, "strerror", None):
        return e.strerror
    return text.split(" (")[0][:120]


def open_error_reason(e):
    """Why h5py could not open a file, in one line (its OSError's messages run over lines):
    truncated (how many bytes), locked, permission denied, or not HDF5."""
    text = " ".join(str(e).split())
    m = re.search(r"truncated file: eof = (\d+).*stored_eof = (\d+)", text)
    if m:
        return (f"truncated: {int(m.group(1)):,} of its {int(m.group(2)):,} bytes are "
                "there (a copy cut short, or a full disk?)")
    if "errno = 11" in text or "Errno 11" in text or "unable to lock file" in text:
        return ("locked: another process is writing it (a running simulate?); "
                "wait for it to finish")
    if "Permission denied" in text or "errno = 13" in text:
        return "permission denied"
    return f"not an HDF5 file ({text.split(' (')[0][:120]})"


def check_frame(f, index, needs=None):
    """FormatError naming the frame and what is wrong when frame ``index`` lacks a
    dataset of the contract or one of the wrong length (a damaged or hand-edited file).
    ``needs``: None (every dataset of FRAME_FIELDS and the attributes time, step, dt) or
    the datasets the caller reads (then only the attribute time is required, and the
    particle count comes from the frame's position where /particles/mass is missing)."""
    name = f"{index:06d}"
    if name not in f["frames"]:
        raise FormatError(f"frame {index}: missing")
    g = f["frames"][name]
    fields = FRAME_FIELDS if needs is None else tuple(needs)
    if "particles/mass" in f:
        n = f["particles/mass"].shape[0]
    else:
        n = g["position"].shape[0] if "position" in g and g["position"].shape else 0
    for key in ("time", "step", "dt") if needs is None else ("time",):
        if key not in g.attrs:
            raise FormatError(f"frame {index}: no attribute {key}")
    for field in fields:
        if field not in g:
            raise FormatError(f"frame {index}: no dataset {field}")
        shape = g[field].shape
        if not shape or shape[0] != n or (field in ("position", "velocity") and shape != (n, 3)):
            raise FormatError(f"frame {index}: dataset {field} has shape {shape}, expected "
                              f"{(n, 3) if field in ('position', 'velocity') else (n,)}")


def check_positions(index, position):
    """FormatError naming frame ``index`` and how many of its particles have a position
    that is not finite (NaN or inf): a damaged or hand-edited file, as the solver stops
    at a blow-up before it writes one. The frame is refused whole rather than drawn
    without those particles, which would show a surface or a count that is not the run's
    (docs/frames.md)."""
    bad = int(np.count_nonzero(~np.isfinite(np.asarray(position)).all(axis=-1)))
    if bad:
        raise FormatError(f"frame {index}: {bad} of {len(position)} particles have a "
                          "position that is not finite (NaN or inf)")


def frame_names(f):
    """Names of the frames in order (numeric, so frame 1000000 follows 999999)."""
    return sorted(f["frames"].keys(), key=int)


def read_frame(f, index, needs=None):
    """Dict of arrays plus 'time', 'step', 'dt' (those it has, with ``needs``) for frame
    number ``index`` (FormatError naming the frame if it is damaged, check_positions'
    included; ``needs`` as check_frame's)."""
    check_frame(f, index, needs)
    g = f["frames"][f"{index:06d}"]
    try:
        out = {name: g[name][()] for name in g.keys() if name != "bodies"}
        if "bodies" in g:
            out["bodies"] = {name: g["bodies"][name][()] for name in g["bodies"].keys()}
    except (OSError, KeyError) as e:
        why = " ".join(str(e).split())[:120]
        raise FormatError(f"frame {index}: unreadable ({why})") from None
    if "position" in out:
        check_positions(index, out["position"])
    out.update({k: g.attrs[k] for k in ("time", "step", "dt") if k in g.attrs})
    return out


def info(path):
    """Summary of a frame file: what the run did (io/summary.summarise; its keys are listed
    in docs/frames.md), a JSON-serialisable dict."""
    from .summary import summarise  # summary reads the file through this module

    return summarise(path)


def parse_frames(spec, count):
    """Frame indices from a slice text like '10:50:2', '5', ':' or None (all)."""
    if spec is None or spec.strip() in ("", ":"):
        return list(range(count))
    try:
        if ":" in spec:
            parts = [int(p) if p.strip() else None for p in spec.split(":")]
            if len(parts) > 3 or parts[2:] == [0]:
                raise ValueError
            chosen = list(range(count))[slice(*parts)]
        else:
            chosen = None
            k = int(spec)
    except ValueError:
        raise FormatError(f"--frames {spec}: expected START:STOP:STEP or a frame number") from None
    if chosen is not None:
        # the syntax is right; the range may still hold none of the file's frames
        if not chosen:
            raise FormatError(f"--frames {spec}: selects no frame (the file has {count} "
                              f"frames, 0..{count - 1})")
        return sorted(chosen)
    if not 0 <= k < count:
        raise FormatError(f"--frames {spec}: the file has frames 0..{count - 1}")
    return [k]
