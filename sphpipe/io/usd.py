"""USD output (Blender, Houdini, usdview): one binary ``.usdc`` per sequence.

``write_surface_usd`` gathers the per-frame surface meshes that ``sphpipe reconstruct``
wrote (read back with io.meshes.read_mesh) into ``surface.usdc``: one UsdGeomMesh per
part (``surface``, or ``liquid`` and ``solid`` with ``--by phase``) under ``/surfaces``,
with points, faceVertexCounts, faceVertexIndices, normals, extent and every vertex
attribute as a vertex primvar (velocity as one vector primvar) time-sampled per frame,
the time code being the frame number. ``write_particles_usd`` does the same for a
frame file's particles as one UsdGeomPoints (``sphpipe export --format usd``).

Stage metadata: timeCodesPerSecond = framesPerSecond = the frame file's fps, start and
end time code = the first and last frame written, metersPerUnit = 1, upAxis = Z.

pxr (the pip package usd-core) is imported inside the functions, so the rest of sphpipe
works without it; without it, UsdUnavailable (one line) says how to install it.
"""

import hashlib
import json
import os

import numpy as np

from .atomic import atomic_path, write_text
from .frames import FormatError

MISSING = "usd needs usd-core: pip install 'sphpipe[usd]'"
SURFACE_NAME = "surface.usdc"
PARTICLES_NAME = "particles.usdc"
BOUNDARY_NAME = "boundary.usdc"
ROOT = "/surfaces"
# the mesh formats whose files keep every vertex attribute, in the order the USD is
# built from (the first asked for; vtu added when none is)
SOURCES = ("vtu", "ply", "vtk")


class UsdUnavailable(FormatError):
    """``--format usd`` without pxr (usd-core) installed."""


class MeshFormats(tuple):
    """The mesh formats reconstruct writes per frame (a tuple of io.meshes.FORMATS),
    with ``usd`` True when a ``surface.usdc`` is to be built from the ``source`` ones."""

    usd = False
    source = None

    def __new__(cls, formats, usd=False, source=None):
        obj = super().__new__(cls, formats)
        obj.usd, obj.source = bool(usd), source
        return obj

    def __reduce__(self):  # picklable for the worker processes and Dask tasks
        return (MeshFormats, (tuple(self), self.usd, self.source))


def mesh_formats(formats):
    """MeshFormats of a list of format names that may hold 'usd': the others, plus vtu
    when none of them keeps the vertex attributes (SOURCES); UsdUnavailable without pxr."""
    formats = tuple(formats)
    if "usd" not in formats:
        return MeshFormats(formats)
    pxr()
    rest = tuple(f for f in formats if f != "usd")
    source = next((f for f in SOURCES if f in rest), None)
    if source is None:
        source, rest = "vtu", rest + ("vtu",)
    return MeshFormats(rest, usd=True, source=source)


def pxr():
    """(Usd, UsdGeom, Sdf, Vt) of pxr; UsdUnavailable when usd-core is not installed."""
    try:
        from pxr import Sdf, Usd, UsdGeom, Vt
    except ImportError:
        raise UsdUnavailable(MISSING) from None
    return Usd, UsdGeom, Sdf, Vt


def fps_of(frames_path):
    """Frames per second of a frame file: frame k is at t = k / fps (the last frame with
    t > 0 gives it); a file of one frame: its scene's simulation.fps (30 by default)."""
    import tomllib

    import h5py

    with h5py.File(frames_path, "r") as f:
        names = sorted(f["frames"])
        for name in reversed(names):
            t = float(f["frames"][name].attrs["time"])
            if int(name) > 0 and t > 0:
                return float(f"{int(name) / t:.12g}")
        scene = str(f.attrs.get("scene", ""))
    try:
        return float(tomllib.loads(scene).get("simulation", {}).get("fps", 30.0))
    except (tomllib.TOMLDecodeError, TypeError, ValueError):
        return 30.0


def _stage(fps, first, last):
    Usd, UsdGeom, _, _ = pxr()
    stage = Usd.Stage.CreateInMemory()
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    stage.SetStartTimeCode(first)
    stage.SetEndTimeCode(last)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    return stage


def _save(stage, path):
    """Write the in-memory ``stage`` to ``path`` (binary crate) atomically."""
    with atomic_path(path, ext="usdc") as tmp:
        try:
            done = stage.GetRootLayer().Export(tmp)
        except Exception as e:  # noqa: BLE001  pxr raises Tf.ErrorException
            raise OSError(" ".join(str(e).split())[:200] or "USD could not write it") from None
        if not done:
            raise OSError("USD could not write it")


def _value_type(a):
    """(Sdf value type name, element size) of a per-point array ``a``."""
    _, _, Sdf, _ = pxr()
    T = Sdf.ValueTypeNames
    wide = a.ndim == 2
    if a.dtype.kind in "iub":
        return (T.IntArray, a.shape[1] if wide else 1)
    double = a.dtype.itemsize == 8
    if wide and a.shape[1] == 3:
        return (T.Vector3dArray if double else T.Vector3fArray, 1)
    return (T.DoubleArray if double else T.FloatArray, a.shape[1] if wide else 1)


def _vt(a, type_name):
    """``a`` as the Vt array of the Sdf type ``type_name``."""
    _, _, Sdf, Vt = pxr()
    T = Sdf.ValueTypeNames
    cls = {T.IntArray: (Vt.IntArray, np.int32), T.FloatArray: (Vt.FloatArray, np.float32),
           T.DoubleArray: (Vt.DoubleArray, np.float64),
           T.Vector3fArray: (Vt.Vec3fArray, np.float32),
           T.Vector3dArray: (Vt.Vec3dArray, np.float64)}[type_name]
    a = np.ascontiguousarray(np.asarray(a).astype(cls[1]))
    if cls[0] not in (Vt.Vec3fArray, Vt.Vec3dArray):
        a = a.reshape(-1)
    return cls[0].FromNumpy(a)


def _set_primvars(prim, arrays, time, made):
    """Time-sample every per-point array of ``arrays`` as a vertex primvar of ``prim``
    (``made``: the primvars created so far, by name)."""
    _, UsdGeom, _, _ = pxr()
    api = UsdGeom.PrimvarsAPI(prim)
    for name, a in arrays.items():
        a = np.asarray(a)
        if name not in made:
            type_name, size = _value_type(a)
            made[name] = (api.CreatePrimvar(name, type_name, UsdGeom.Tokens.vertex, size),
                          type_name)
        pv, type_name = made[name]
        pv.Set(_vt(a, type_name), time)


def _extent(points):
    p = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    if not len(p):
        return np.zeros((2, 3), dtype=np.float32)
    return np.stack([p.min(axis=0), p.max(axis=0)])


def write_surface_usd(path, parts, fps):
    """Write ``path`` (a .usdc) from the meshes ``parts``: {part name: [(frame, mesh
    file), ...]}; each mesh file's points, triangles, normals and attributes become
    time samples at the frame number. Raises UsdUnavailable, OSError, ValueError."""
    from .meshes import read_mesh

    Usd, UsdGeom, _, Vt = pxr()
    frames = sorted({k for files in parts.values() for k, _ in files})
    stage = _stage(fps, frames[0] if frames else 0, frames[-1] if frames else 0)
    root = UsdGeom.Xform.Define(stage, ROOT)
    stage.SetDefaultPrim(root.GetPrim())
    for part, files in parts.items():
        mesh = UsdGeom.Mesh.Define(stage, f"{ROOT}/{part}")
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)  # triangles, not a cage
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        attrs = {"points": mesh.CreatePointsAttr(), "faceVertexCounts":
                 mesh.CreateFaceVertexCountsAttr(), "faceVertexIndices":
                 mesh.CreateFaceVertexIndicesAttr(), "normals": mesh.CreateNormalsAttr(),
                 "extent": mesh.CreateExtentAttr()}
        made, empty = {}, []
        for k, file in sorted(files):
            t = Usd.TimeCode(k)
            if _no_vertices(file):  # a frame without particles of the part (meshio
                empty.append(t)     # reads no empty VTU): empty arrays
                points, faces, data = np.zeros((0, 3), np.float32), np.zeros((0, 3)), {}
            else:
                points, faces, data = read_mesh(file)
            faces = np.asarray(faces, dtype=np.int32).reshape(-1, 3)
            attrs["points"].Set(Vt.Vec3fArray.FromNumpy(
                np.ascontiguousarray(points, dtype=np.float32).reshape(-1, 3)), t)
            attrs["faceVertexCounts"].Set(Vt.IntArray.FromNumpy(
                np.full(len(faces), 3, dtype=np.int32)), t)
            attrs["faceVertexIndices"].Set(Vt.IntArray.FromNumpy(faces.reshape(-1)), t)
            normals = data.pop("normals", np.zeros((len(points), 3), np.float32))
            attrs["normals"].Set(Vt.Vec3fArray.FromNumpy(
                np.ascontiguousarray(normals, dtype=np.float32)), t)
            attrs["extent"].Set(Vt.Vec3fArray.FromNumpy(_extent(points)), t)
            _set_primvars(mesh.GetPrim(), data, t, made)
        for pv, type_name in made.values():
            for t in empty:
                pv.Set(_vt(np.zeros(0), type_name), t)
    _save(stage, path)
    return path


def _no_vertices(path):
    """Whether the mesh ``path`` has no vertex, as its sidecar says."""
    try:
        with open(f"{path}.json") as fh:
            return json.load(fh).get("vertices", 1) == 0
    except (OSError, ValueError, AttributeError):
        return False


def surface_parts(out_dir, tags, fmt, count):
    """{part name: [(frame, mesh file), ...]}: the ``fmt`` meshes in ``out_dir`` of the
    parts ``tags`` ('' or '_liquid', '_solid') for frames 0 .. count - 1 that exist
    (those of earlier calls with other --frames too, as the .series lists them)."""
    from .meshes import mesh_name

    parts = {}
    for tag in tags:
        files = [(k, os.path.join(out_dir, mesh_name(k, fmt, tag))) for k in range(count)]
        parts[tag.strip("_") or "surface"] = [(k, p) for k, p in files if os.path.exists(p)]
    return parts


def _signature(parts, fps):
    """What ``surface.usdc`` is made of: per mesh its name, size and sidecar's content."""
    h = hashlib.blake2b(digest_size=16)
    h.update(repr(float(fps)).encode())
    for part, files in sorted(parts.items()):
        for k, p in files:
            try:
                with open(f"{p}.json", "rb") as fh:
                    side = fh.read()
            except OSError:
                side = b""
            h.update(f"{part}/{k}/{os.path.basename(p)}/{os.path.getsize(p)}/".encode())
            h.update(hashlib.blake2b(side, digest_size=16).digest())
    return h.hexdigest()


def update_surface_usd(out_dir, tags, fmt, count, frames_path, force=False):
    """Build ``out_dir/surface.usdc`` from the meshes (surface_parts) unless it exists
    and was built from the same meshes (its sidecar ``surface.usdc.json``). Returns
    whether it was written."""
    path = os.path.join(out_dir, SURFACE_NAME)
    parts = surface_parts(out_dir, tags, fmt, count)
    fps = fps_of(frames_path)
    sig = _signature(parts, fps)
    side = f"{path}.json"
    if not force and os.path.exists(path):
        try:
            with open(side) as fh:
                if json.load(fh).get("signature") == sig:
                    return False
        except (OSError, ValueError, AttributeError):
            pass
    try:
        write_surface_usd(path, parts, fps)
    except (OSError, ValueError) as e:
        why = " ".join(str(e).split())[:200] or type(e).__name__
        raise FormatError(f"{path}: cannot write ({why})") from None
    frames = sorted({k for files in parts.values() for k, _ in files})
    write_text(side, json.dumps({"signature": sig, "fps": fps, "source": fmt,
                                 "parts": sorted(parts), "frames": frames}, indent=1))
    return True


class PointsWriter:
    """A time-sampled UsdGeomPoints ``/particles``: ``add(frame, position, arrays)`` per
    frame (positions, ``velocities`` from arrays['velocity'], widths = ``width`` per
    point, every array a vertex primvar), then ``save(path)``."""

    def __init__(self, fps, first, last, width, name="particles"):
        _, UsdGeom, _, _ = pxr()
        self.stage = _stage(fps, first, last)
        self.points = UsdGeom.Points.Define(self.stage, f"/{name}")
        self.stage.SetDefaultPrim(self.points.GetPrim())
        self.points.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
        self.width = float(width)
        self.made = {}

    def add(self, frame, position, arrays, time=None):
        Usd, _, _, Vt = pxr()
        t = Usd.TimeCode.Default() if time == "default" else Usd.TimeCode(frame)
        p = np.ascontiguousarray(position, dtype=np.float32).reshape(-1, 3)
        pts = self.points
        pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p), t)
        pts.GetExtentAttr().Set(Vt.Vec3fArray.FromNumpy(_extent(p)), t)
        pts.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(
            np.full(len(p), self.width, dtype=np.float32)), t)
        if "velocity" in arrays:
            pts.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(
                arrays["velocity"], dtype=np.float32).reshape(-1, 3)), t)
        _set_primvars(pts.GetPrim(), arrays, t, self.made)

    def save(self, path):
        _save(self.stage, path)
        return path
