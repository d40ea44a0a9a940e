"""Other tools' particle files as reconstruct's input: VTK, VTU and PLY point sets
(meshio), splashsurf's binary XYZ and BGEO (pysplashsurf's reader), one file or a
sequence (a glob pattern or a folder), ordered by the number in the file names.

A sequence's file k (in that order) is frame k: its mesh is ``frame_NNNNNN``. The
positions are required; every other per-point array is carried onto the mesh vertices
(run.reconstruct_frame). Particles are liquid unless the file has a ``phase`` array.
The particle spacing comes from ``--spacing``: none of these formats says it.
docs/surfaces.md, "Other tools' particle files".
"""

import glob
import hashlib
import os
import re

import numpy as np

from ..io.frames import FormatError, parse_frames
from ..io.meshes import mesh_name
from ..phases import Phase

# file extension -> format
EXTENSIONS = {".vtk": "vtk", ".vtu": "vtu", ".ply": "ply", ".xyz": "xyz", ".bgeo": "bgeo"}
_KNOWN = ", ".join(EXTENSIONS)
_NUMBER = re.compile(r"(\d+)(?!.*\d)")
# a vector's components as separate arrays (PLY: sphpipe export writes velocity as
# vx, vy, vz and another vector NAME as NAME_x, NAME_y, NAME_z): joined again
_VECTOR_PREFIX = {"v": "velocity"}


def is_particle_source(spec):
    """Whether ``spec`` names other tools' particle files (a glob pattern, a folder, or
    a file with one of EXTENSIONS) rather than a sphpipe frame file."""
    spec = str(spec)
    return (any(c in spec for c in "*?[") or os.path.isdir(spec)
            or os.path.splitext(spec)[1].lower() in EXTENSIONS)


def _number(path):
    m = _NUMBER.search(os.path.splitext(os.path.basename(path))[0])
    return None if m is None else int(m.group(1))


def particle_files(spec):
    """The particle files of ``spec`` in sequence order (the number in each name);
    FormatError (one line naming ``spec``) for no file, a file of another kind or an
    order that the names do not give."""
    spec = str(spec)
    if os.path.isdir(spec):
        files = [os.path.join(spec, n) for n in sorted(os.listdir(spec))
                 if os.path.splitext(n)[1].lower() in EXTENSIONS and _number(n) is not None
                 and os.path.isfile(os.path.join(spec, n))]
        if not files:
            raise FormatError(f"{spec}: no numbered particle files ({_KNOWN}) in the folder")
        kinds = sorted({os.path.splitext(p)[1].lower() for p in files})
        if len(kinds) > 1:
            raise FormatError(f"{spec}: holds particle files of several formats "
                              f"({', '.join(kinds)}); give a pattern such as "
                              f"'{os.path.join(spec, '*' + kinds[0])}'")
    elif any(c in spec for c in "*?["):
        files = sorted(p for p in glob.glob(spec) if os.path.isfile(p))
        if not files:
            raise FormatError(f"{spec}: matches no file")
        for p in files:
            if os.path.splitext(p)[1].lower() not in EXTENSIONS:
                raise FormatError(f"{spec}: matches {p}, not a particle file "
                                  f"(expected {_KNOWN})")
    else:
        if not os.path.isfile(spec):
            raise FormatError(f"{spec}: no such file")
        return [spec]
    if len(files) > 1:
        unnumbered = [p for p in files if _number(p) is None]
        if unnumbered:
            raise FormatError(f"{spec}: {unnumbered[0]} has no number in its name to order "
                              f"the sequence by")
        seen = {}
        for p in files:
            if _number(p) in seen:
                raise FormatError(f"{spec}: {seen[_number(p)]} and {p} have the same number")
            seen[_number(p)] = p
        files.sort(key=_number)
    return files


def read_particles(path):
    """(positions (N, 3), {name: (N,) or (N, k) array}) of one particle file; FormatError (one line naming the file) when it cannot be read, has no points or
    has coordinates that are not finite."""
    fmt = EXTENSIONS.get(os.path.splitext(str(path))[1].lower())
    if fmt is None:
        raise FormatError(f"{path}: not a particle file (expected {_KNOWN})")
    if fmt == "xyz":
        points, data = _read_xyz(path), {}
    else:
        points, data = _read_meshio(path, fmt)
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise FormatError(f"{path}: points of shape {points.shape}, expected (N, 3)")
    if len(points) == 0:
        raise FormatError(f"{path}: no points in it")
    points = _native(points)
    if not np.all(np.isfinite(points)):
        raise FormatError(f"{path}: coordinates that are not finite")
    arrays = {}
    for name, a in _join_vectors(data).items():
        a = np.asarray(a)
        if a.dtype == bool:
            a = a.astype(np.int8)
        if (a.dtype.kind not in "iuf" or a.ndim not in (1, 2) or len(a) != len(points)
                or name.lower() == "normals"):
            continue  # not a per-point number (or particle normals: the mesh has its own)
        arrays[name] = _native(a[:, 0] if a.ndim == 2 and a.shape[1] == 1 else a)
    return points, arrays


def _native(a):
    """``a`` in the machine's byte order (BGEO's arrays are big-endian)."""
    return a.astype(a.dtype.newbyteorder("=")) if not a.dtype.isnative else a


def _read_xyz(path):
    """splashsurf's XYZ: the raw bytes of float32 x, y, z triples, little-endian."""
    try:
        size = os.path.getsize(path)
        if size % 12:
            raise FormatError(f"{path}: {size} bytes, not a whole number of float32 "
                              f"(x, y, z) triples (12 bytes each)")
        return np.fromfile(path, dtype="<f4").reshape(-1, 3)
    except OSError as e:
        raise FormatError(f"{path}: cannot read ({e.strerror or e})") from None


def _read_meshio(path, fmt):
    # meshio's own read() prints a failed reader's message and calls sys.exit(1): its
    # format's reader is called instead, which raises
    from meshio._helpers import reader_map

    if fmt == "bgeo":
        import pysplashsurf.bgeo  # noqa: F401  registers meshio's "bgeo" reader
    try:
        m = reader_map[fmt](str(path))
    except OSError as e:
        raise FormatError(f"{path}: cannot read ({e.strerror or e})") from None
    except Exception as e:  # noqa: BLE001  meshio and the BGEO reader raise many kinds
        why = " ".join(str(e).split())[:120] or type(e).__name__
        raise FormatError(f"{path}: not a readable {fmt.upper()} particle file ({why})") from None
    return m.points, dict(m.point_data)


def _join_vectors(data):
    """The point arrays with a vector's components (vx, vy, vz; NAME_x, NAME_y, NAME_z)
    joined into one (N, 3) array (velocity; NAME)."""
    out = dict(data)
    for name in list(data):
        if not (name.endswith("x") and name[:-1]):
            continue
        prefix = name[:-1]
        parts = [prefix + c for c in "xyz"]
        if prefix in _VECTOR_PREFIX:
            joined = _VECTOR_PREFIX[prefix]
        elif prefix.endswith("_"):
            joined = prefix[:-1]
        else:
            continue
        if joined in out or not all(p in out and np.ndim(out[p]) == 1 for p in parts):
            continue
        out[joined] = np.stack([np.asarray(out.pop(p)) for p in parts], axis=1)
    return out


UPS = ("z", "y")  # --up: the axis a file's "up" is (SPlisHSPlasH and Houdini: y)


def to_z_up(a, up):
    """(N, 3) positions or vectors of a file whose up axis is ``up``, in sphpipe's
    frame (z up): y-up (x, y, z) becomes (x, -z, y), a turn of 90 degrees about x."""
    a = np.asarray(a)
    if up == "z" or a.ndim != 2 or a.shape[1] != 3:
        return a
    return np.stack([a[:, 0], -a[:, 2], a[:, 1]], axis=1)


def frame_data(path, up="z"):
    """reconstruct_frame's view of one particle file: position, phase (the file's, else
    every particle liquid), time 0 and ``attributes`` (every per-point array, phase
    included) to carry onto the vertices; with ``up`` "y" positions and every 3-vector
    turned to z up (to_z_up)."""
    points, arrays = read_particles(path)
    points = to_z_up(points, up)
    arrays = {n: to_z_up(a, up) for n, a in arrays.items()}
    if "phase" in arrays:
        arrays["phase"] = np.rint(arrays["phase"]).astype(np.int8)
    else:
        arrays["phase"] = np.full(len(points), Phase.LIQUID, dtype=np.int8)
    return dict(position=points, phase=arrays["phase"], attributes=arrays)


def plan_particles(spec, out_dir, formats, frames, force, by, spacing, params, materials,
                   up=None):
    """run.plan_reconstruct for other tools' particle files ``spec`` (is_particle_source):
    ``params`` the SurfaceParams keywords, ``spacing`` --spacing (required: none of
    these formats carries the particle spacing).
    Every chosen file is read before anything is written: one that cannot be read, or
    has no points, is a FormatError (one line). Returns a run.ReconstructPlan."""
    from . import run

    if materials is not None:
        raise FormatError(f"{spec}: --materials needs a frame file's material names; other "
                          f"tools' particle files have none")
    up = "z" if up is None else str(up).lower()
    if up not in UPS:
        raise FormatError(f"--up {up}: expected one of {', '.join(UPS)}")
    files = particle_files(spec)
    if spacing is None:
        raise FormatError(f"{spec}: other tools' particle files do not say their particle "
                          f"spacing; give --spacing M (metres: twice splashsurf's -r)")
    if not (np.isfinite(spacing) and spacing > 0):
        raise FormatError(f"--spacing {spacing}: expected the particle spacing in metres, "
                          f"above 0")
    try:
        chosen = parse_frames(frames, len(files))
    except FormatError as e:
        raise FormatError(f"{spec}: {e}") from None
    digests = {}
    for k in chosen:
        points, _ = read_particles(files[k])
        digests[k] = hashlib.blake2b(np.ascontiguousarray(points).tobytes(),
                                     digest_size=16).hexdigest()
    try:
        surface = run.surface_params(spacing, **params)
    except FormatError as e:
        raise FormatError(f"{spec}: {e}") from None
    meta = {"params": surface.as_dict(), "by": by, "spacing": float(spacing), "up": up}
    os.makedirs(out_dir, exist_ok=True)
    outputs = run._outputs(formats, by)
    series = {o: os.path.join(out_dir, f"surface{o[0]}.{o[1]}.series") for o in outputs}
    entries = {tag: dict(run._read_series(path)) for tag, path in series.items()}
    todo, skipped = [], 0
    for k in chosen:
        for tag, f_ in outputs:
            entries[tag, f_][mesh_name(k, f_, tag)] = float(k)
        if not force and run._frame_up_to_date(out_dir, formats, by, k, meta, digests[k]):
            skipped += 1
        else:
            todo.append((k, digests[k]))
    # each file relative to the meshes (a folder moved as a whole still names them)
    names = [os.path.relpath(os.path.abspath(p), os.path.abspath(str(out_dir))) for p in files]
    job = dict(frames_path=str(spec), out_dir=str(out_dir), formats=formats, params=surface,
               by=by, meta=meta, materials=None, up=up,
               particle_files=[os.path.abspath(p) for p in files],
               particle_names=names)
    return run.ReconstructPlan(job=job, todo=todo, chosen=chosen, skipped=skipped, bad=[],
                               entries=entries, series=series, count=len(files))
