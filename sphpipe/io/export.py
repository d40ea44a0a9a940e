"""Export a frame file's particles for other tools: one file per frame (`sphpipe export`).

Each chosen frame becomes ``particles_NNNNNN.EXT`` (NNNNNN: the frame number, six
digits, as in the frame file) holding the frame's particles, those waiting in an emitter
(phase 4) left out: the positions as the points (float32), and as point attributes
every other per-particle dataset of the frame, the per-particle constants of
/particles and ``id``, the particle's row in the frame file (rows are the same particle
in every frame; with waiting particles left out, a point's index is not). Nothing is
hard-coded: what the file holds is what is written. With ``boundary`` the wall particles
(/boundary) are written once, as ``boundary.EXT``.

Formats: VTK legacy 4.2 binary (splashsurf reads 4.2, not meshio's default 5.1), VTU
(binary, zlib), PLY (binary; a vector dataset as one scalar property per axis: velocity
as vx, vy, vz) and CSV (a header of column names, then one row per particle); USD is one
``particles.usdc`` for the whole sequence, a time-sampled UsdGeomPoints (io.usd; the
time code is the frame number). BGEO is not written: see UNAVAILABLE. docs/frames.md,
"Exporting particles", says what is in the files; tests/test_export.py and
tests/test_usd.py read every format back.
"""

import os

import numpy as np

from .atomic import atomic_path
from .frames import (PHASE_WAITING, VERTEX_INDEX, FormatError, frame_names, open_frames,
                     os_error_text, parse_frames, read_frame)

FORMATS = ("vtk", "vtu", "ply", "csv")
# formats of one file for every frame (time samples) instead of one file per frame
SEQUENCE_FORMATS = ("usd",)
# formats asked for that cannot be written, and why (one line for the user)
UNAVAILABLE = {
    "bgeo": "no maintained Python library writes BGEO particles with attributes "
            "(pysplashsurf reads BGEO, and its `splashsurf convert` writes positions only; "
            "partio has no installable release on PyPI); export ply or csv for Houdini",
}
NAME = "particles_{frame:06d}.{ext}"
BOUNDARY_NAME = "boundary.{ext}"
USD_NAME, USD_BOUNDARY_NAME = "particles.usdc", "boundary.usdc"  # --format usd
# how meshio is told to write each mesh format: binary, VTK as legacy 4.2
_MESHIO = {"vtk": "vtk42", "vtu": "vtu", "ply": "ply"}
# the axis columns of a vector dataset in PLY and CSV: velocity -> vx, vy, vz
_AXES = "xyz"
_PREFIX = {"position": "", "velocity": "v"}


class ExportError(ValueError):
    """An export that cannot be done (one line for the user)."""


def check_format(fmt):
    """``fmt`` if it is one of FORMATS, else ExportError saying what is expected (or why
    it cannot be written)."""
    name = str(fmt).strip().lower()
    if name in UNAVAILABLE:
        raise ExportError(f"--format {fmt}: not available: {UNAVAILABLE[name]}")
    if name not in FORMATS + SEQUENCE_FORMATS:
        raise ExportError(f"--format {fmt}: expected one of "
                          f"{', '.join(FORMATS + SEQUENCE_FORMATS)}")
    if name == "usd":
        from .usd import pxr

        pxr()  # UsdUnavailable (one line) before anything is written
    return name


def export_particles(frames_path, out_dir, fmt, frames=None, boundary=False, progress=None):
    """Write the particles of the chosen frames of ``frames_path`` into ``out_dir``, one
    file per frame.

    Parameters
    ----------
    frames_path : a sphpipe frame file (HDF5).
    out_dir : folder for the files (made if missing).
    fmt : one of FORMATS, or 'usd' (SEQUENCE_FORMATS): one ``particles.usdc`` holding
        every chosen frame as time samples (and ``boundary.usdc``).
    frames : slice text ('10:50:2'), a frame number, or None for all (the syntax of
        ``sphpipe reconstruct --frames``).
    boundary : also write the wall particles once, as ``boundary.EXT``.
    progress : callable(done, total) called after each file.

    Returns a dict: ``written`` (files written), ``files`` (their paths, frames in order,
    then the walls' file; usd: particles.usdc, then boundary.usdc), ``frames`` (the frame numbers written), ``points`` (the
    particles in each frame's file), ``boundary`` (the walls' file or None) and ``bad``
    (one line per damaged frame, skipped; the others are written).

    Raises ExportError or FormatError (one line naming the file) before anything is
    written when the format, the file or the frame selection is wrong.
    """


    ext = check_format(fmt)
    with open_frames(frames_path) as f:
        try:
            chosen = parse_frames(frames, len(frame_names(f)))
        except FormatError as e:
            raise FormatError(f"{frames_path}: {e}") from None
        _make_folder(out_dir)
        n = f["particles/mass"].shape[0]
        constants = _per_particle(f["particles"], n, skip=(VERTEX_INDEX,))
        files, written, points, bad = [], [], [], []
        total = len(chosen) + bool(boundary)
        usd = _usd_writer(frames_path, f, chosen) if ext == "usd" else None
        for done, k in enumerate(chosen, 1):
            try:
                data = read_frame(f, k)
            except FormatError as e:
                bad.append(f"{frames_path}: {e}")
            else:
                keep = _not_waiting(data, n)
                arrays = {name: data[name] for name in _frame_datasets(data, n)}
                arrays.update((name, a) for name, a in constants.items() if name not in arrays)
                arrays = {name: a[keep] for name, a in arrays.items()}
                arrays["id"] = np.flatnonzero(keep).astype(np.int32)
                if usd is not None:
                    usd.add(k, data["position"][keep],
                            {name: _storable(a) for name, a in arrays.items()})
                else:
                    path = os.path.join(str(out_dir), NAME.format(frame=k, ext=ext))
                    write_points(path, ext, data["position"][keep], arrays)
                    files.append(path)
                written.append(k)
                points.append(int(keep.sum()))
            if progress:
                progress(done, total)
        if usd is not None:
            files.append(_save_usd(usd, os.path.join(str(out_dir), USD_NAME)))
        walls = None
        if boundary:
            b = f["boundary"]
            nb = b["position"].shape[0]
            wall_data = _per_particle(b, nb, skip=("position", VERTEX_INDEX))
            if usd is not None:  # the walls never move: default (time-less) values
                walls = os.path.join(str(out_dir), USD_BOUNDARY_NAME)
                _save_usd(_usd_writer(frames_path, f, chosen, b["position"][()], wall_data),
                          walls)
            else:
                walls = os.path.join(str(out_dir), BOUNDARY_NAME.format(ext=ext))
                write_points(walls, ext, b["position"][()], wall_data)
            files.append(walls)
            if progress:
                progress(total, total)
    return dict(written=len(files), files=files, frames=written, points=points,
                boundary=walls, bad=bad)


def write_points(path, ext, position, arrays):
    """Write the points ``position`` (M, 3) with the point attributes ``arrays`` (name ->
    (M,) or (M, k) array) to ``path`` in format ``ext``, under a temporary name renamed
    once complete."""
    position = np.asarray(position, dtype=np.float32)
    arrays = {name: _storable(a) for name, a in arrays.items()}
    try:
        with atomic_path(path, ext=ext) as tmp:
            if ext == "csv":
                _write_csv(tmp, position, arrays)
            else:
                _write_mesh(tmp, ext, position, arrays)
    except OSError as e:
        raise ExportError(f"{path}: cannot write ({os_error_text(e)})") from None


def _write_mesh(tmp, ext, position, arrays):
    import meshio

    m = len(position)
    if ext == "ply":  # meshio's PLY writer keeps scalar properties only
        arrays = dict(_columns(arrays))
        cells = []  # a point cloud: vertices, no faces
    else:  # one vertex cell per particle: ParaView draws cells, not bare points
        cells = [("vertex", np.arange(m, dtype=np.int64).reshape(m, 1))]
    meshio.write(tmp, meshio.Mesh(position, cells, point_data=arrays),
                 file_format=_MESHIO[ext], binary=True)


def _write_csv(tmp, position, arrays):
    cols = list(_columns({"position": position, **arrays}))
    names = [name for name, _ in cols]
    # float32 in 9 significant digits and float64 in 17 read back to the same value
    fmts = ["%d" if a.dtype.kind in "iu" else ("%.9g" if a.dtype.itemsize <= 4 else "%.17g")
            for _, a in cols]
    table = np.column_stack([a.astype(np.float64) for _, a in cols])
    np.savetxt(tmp, table, fmt=fmts, delimiter=",", header=",".join(names), comments="")


def _columns(arrays):
    """(name, 1-D array) per column: a vector dataset as one column per axis (velocity
    -> vx, vy, vz; position -> x, y, z; another NAME -> NAME_x, ...)."""
    for name, a in arrays.items():
        if a.ndim == 1:
            yield name, a
            continue
        prefix = _PREFIX.get(name, f"{name}_")
        for j in range(a.shape[1]):
            axis = _AXES[j] if a.shape[1] <= 3 else str(j)
            yield f"{prefix}{axis}", a[:, j]


def _storable(a):
    """``a`` as an array every format stores: booleans as int8."""
    a = np.asarray(a)
    return a.astype(np.int8) if a.dtype == bool else a


def _frame_datasets(data, n):
    """Names of the per-particle datasets of a frame (read_frame's dict) other than the
    positions: FRAME_FIELDS' order first (the file's own order), then any others."""
    from .frames import FRAME_FIELDS

    names = [k for k, v in data.items()
             if k != "position" and isinstance(v, np.ndarray) and v.ndim in (1, 2)
             and v.shape[0] == n]
    return sorted(names, key=lambda k: (FRAME_FIELDS.index(k) if k in FRAME_FIELDS
                                        else len(FRAME_FIELDS), k))


def _per_particle(group, n, skip=()):
    """The datasets of the HDF5 ``group`` with one row per particle (``n``), by name."""
    out = {}
    for name in sorted(group.keys()):
        d = group[name]
        if name in skip or not hasattr(d, "shape") or not d.shape or d.shape[0] != n:
            continue
        if len(d.shape) <= 2:
            out[name] = d[()]
    return out


def _not_waiting(data, n):
    """Mask of the particles in the scene (not waiting in an emitter)."""
    phase = data.get("phase")
    return np.ones(n, dtype=bool) if phase is None else phase != PHASE_WAITING


def _make_folder(out_dir):
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as e:
        raise ExportError(f"{out_dir}: cannot make the output folder "
                          f"({os_error_text(e)})") from None


def _usd_writer(frames_path, f, chosen, walls=None, wall_data=None):
    """An io.usd.PointsWriter for the ``chosen`` frames of the open frame file ``f``
    (widths = the particle spacing, the frame file's fps); with ``walls`` (positions)
    and ``wall_data`` the walls' ``/boundary`` points as default (time-less) values."""
    from .usd import PointsWriter, fps_of

    first, last = (min(chosen), max(chosen)) if chosen else (0, 0)
    w = PointsWriter(fps_of(frames_path), first, last, float(f.attrs["particle_spacing"]),
                     name="particles" if walls is None else "boundary")
    if walls is not None:
        w.add(0, walls, {name: _storable(a) for name, a in wall_data.items()}, time="default")
    return w


def _save_usd(writer, path):
    try:
        return writer.save(path)
    except OSError as e:
        raise ExportError(f"{path}: cannot write ({os_error_text(e)})") from None
