"""Writing reconstructed meshes: one file per frame and a ParaView ``.series`` index.

Formats go through meshio: ``vtu`` (the default: zlib-compressed binary XML; ParaView,
PyVista and meshio read every vertex array), ``ply`` (binary; keeps per-vertex
attributes, Blender imports it), ``vtk`` (legacy binary; keeps point data), ``obj`` and
``stl`` (binary; geometry only). Coordinates and float attributes are float32 in every format
(PLY ``property float x``, VTU/VTK ``Float32`` points): a surface mesh needs no more
(float32 rounds a coordinate of 10 m by at most 0.5 micrometres), and doubles made a
dam-break frame's PLY 16% and its VTU 12% larger (measured). Files are written under a
temporary name and renamed, so a file under its final name is always complete.

Vector attributes (the vertex normals, the velocity) are 3-component arrays in VTU and
VTK (``Normals``, ``velocity``) and three scalar properties in PLY, where meshio writes
no vectors: ``nx ny nz`` (the PLY convention for vertex normals, which readers take as
normals) and ``vx vy vz``. ``read_mesh`` joins them again.
"""

import json
import os

import numpy as np

from .atomic import atomic_path, write_text

# in the order the renderer looks for them (render.images.mesh_sequence takes the first
# that has meshes in the folder): the default first, so that a folder that also holds an
# earlier reconstruct's PLYs is drawn from the meshes a default reconstruct keeps current
FORMATS = {"vtu": ".vtu", "ply": ".ply", "vtk": ".vtk", "obj": ".obj", "stl": ".stl"}
DEFAULT_FORMAT = "vtu"
_FORMAT_OF = {ext: fmt for fmt, ext in FORMATS.items()}  # ".vtu" -> "vtu" (read_mesh)
KEEPS_ATTRIBUTES = {"ply", "vtu", "vtk"}
# meshio's writer options: binary PLY, VTK and STL (float32 by the STL standard; meshio
# writes ASCII by default); VTU binary with zlib (meshio's default, spelled out: lzma
# made a dam-break frame 21% smaller but its writing 5 times slower)
_WRITE_OPTIONS = {"ply": {"binary": True}, "vtk": {"binary": True}, "stl": {"binary": True},
                  "vtu": {"binary": True, "compression": "zlib"}}
# vector attribute -> (name in VTU/VTK, its component names in PLY)
VECTORS = {"normals": ("Normals", ("nx", "ny", "nz")),
           "velocity": ("velocity", ("vx", "vy", "vz"))}


def mesh_name(frame, fmt, tag=""):
    return f"frame_{frame:06d}{tag}{FORMATS[fmt]}"


def write_mesh(path, mesh, fmt, metadata=None):
    """Write a SurfaceMesh to ``path`` atomically. ``metadata`` (dict) goes into a
    sidecar ``path + '.json'`` with the reconstruction parameters."""
    import meshio

    cells = [("triangle", np.asarray(mesh.faces, dtype=np.int32))]
    point_data = {}
    if fmt in KEEPS_ATTRIBUTES:
        for k, v in mesh.point_data.items():
            v = np.asarray(v)
            # PLY has no int8 reader in every tool; widen small ints
            v = v.astype(np.int32) if v.dtype.kind in "iu" else v.astype(np.float32)
            if v.ndim == 2:
                name, parts = VECTORS.get(k, (k, tuple(f"{k}_{i}" for i in range(v.shape[1]))))
                if fmt == "ply":
                    point_data.update({c: np.ascontiguousarray(v[:, i])
                                       for i, c in enumerate(parts)})
                else:
                    point_data[name] = v
            else:
                point_data[k] = v
    m = meshio.Mesh(np.asarray(mesh.vertices, dtype=np.float32), cells, point_data=point_data)
    with atomic_path(path, ext=FORMATS[fmt]) as tmp:
        meshio.write(tmp, m, file_format=fmt, **_WRITE_OPTIONS.get(fmt, {}))
    if metadata is not None:
        write_text(f"{path}.json", json.dumps(metadata, indent=1, sort_keys=True),
                   skip_unchanged=False)


def write_series(path, entries):
    """ParaView's JSON ``.series`` index: entries is [(file name, time in s), ...]."""
    doc = {"file-series-version": "1.0",
           "files": [{"name": name, "time": float(t)} for name, t in entries]}
    write_text(path, json.dumps(doc, indent=1))  # unchanged: an up-to-date run touches no file


def read_mesh(path):
    """(points (V, 3), faces (F, 3), point_data) of a mesh file: our own binary PLYs with
    numpy (_read_triangle_ply), anything else through meshio (VTK's PLY reader drops PLY
    attributes, measured with VTK 9.7), with the vector attributes
    under their names in ``VECTORS`` whichever format they were written in. Raises
    OSError or ValueError (meshio's errors, whatever their kind, as ValueError)."""
    # meshio's own read() prints a failed reader's message and calls sys.exit(1) (a
    # damaged VTU, an empty PLY): the format's reader is called instead, which raises
    from meshio._helpers import reader_map

    fmt = _FORMAT_OF.get(os.path.splitext(str(path))[1].lower())
    if fmt is None:
        raise ValueError(f"not a mesh file (expected {', '.join(FORMATS.values())})")
    try:
        fast = _read_triangle_ply(path) if fmt == "ply" else None
        m = reader_map[fmt](str(path)) if fast is None else None
    except OSError:
        raise
    except Exception as e:  # noqa: BLE001  meshio raises many kinds
        why = " ".join(str(e).split())[:120]  # a damaged VTU's ReadError has no text
        raise ValueError(f"damaged or not a {fmt.upper()} file"
                         + (f": {why}" if why else "")) from None
    if fast is not None:
        points, faces, data = fast
    else:
        points = m.points
        faces = m.cells_dict.get("triangle", np.zeros((0, 3), dtype=np.int64))
        data = dict(m.point_data)
    for key, (name, parts) in VECTORS.items():
        if all(c in data for c in parts):
            data[key] = np.stack([data.pop(c) for c in parts], axis=1)
        elif name in data:
            data[key] = data.pop(name)
    return np.asarray(points, dtype=float), np.asarray(faces), data


_PLY_TYPES = {"double": "<f8", "float": "<f4", "int32": "<i4", "int": "<i4", "uint8": "u1",
              "uchar": "u1", "int16": "<i2", "uint32": "<u4", "float32": "<f4", "float64": "<f8"}


def _read_triangle_ply(path):
    """(points, faces, point_data) of a binary little-endian PLY holding only a vertex
    element of scalar properties and triangles as ``list uint8 int32`` (what write_mesh
    writes), read with numpy alone: meshio's general PLY reader took 0.14 s for a
    141k-triangle dam-break mesh, this 0.02 s (measured; same arrays, tested). None for
    any other PLY (meshio reads it)."""
    with open(path, "rb") as fh:
        head = fh.read(4096)
        end = head.find(b"end_header\n")
        if not head.startswith(b"ply\n") or end < 0:
            return None
        lines = head[:end].decode("ascii", "replace").splitlines()
        if "format binary_little_endian 1.0" not in lines:
            return None
        elements, props = [], {}
        for ln in lines:
            w = ln.split()
            if w[:1] == ["element"]:
                elements.append((w[1], int(w[2])))
                props[w[1]] = []
            elif w[:1] == ["property"] and elements:
                props[elements[-1][0]].append(w[1:])
        if [e for e, _ in elements] != ["vertex", "face"] or props["face"] != [
                ["list", "uint8", "int32", "vertex_indices"]]:
            return None
        if any(len(p) != 2 or p[0] not in _PLY_TYPES for p in props["vertex"]):
            return None
        vdtype = np.dtype([(p[1], _PLY_TYPES[p[0]]) for p in props["vertex"]])
        nv, nf = elements[0][1], elements[1][1]
        fh.seek(end + len(b"end_header\n"))
        verts = np.fromfile(fh, dtype=vdtype, count=nv)
        tris = np.fromfile(fh, dtype=np.dtype([("n", "u1"), ("i", "<i4", (3,))]), count=nf)
    if len(verts) != nv or len(tris) != nf or (nf and np.any(tris["n"] != 3)):
        return None  # short file, or polygons other than triangles: meshio says why
    names = vdtype.names
    if names[:3] != ("x", "y", "z"):
        return None
    points = np.stack([verts["x"], verts["y"], verts["z"]], axis=1)
    data = {n: np.ascontiguousarray(verts[n]) for n in names[3:]}
    return points, tris["i"].astype(np.int64), data
