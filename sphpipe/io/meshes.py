"""Writing reconstructed meshes: one file per frame and a ParaView ``.series`` index.

Formats go through meshio: ``ply`` (default; keeps per-vertex attributes, Blender
imports it), ``vtu`` and ``vtk`` (ParaView; keep point data), ``obj`` and ``stl``
(geometry only). Files are written under a temporary name and renamed, so a file
under its final name is always complete.
"""

import json
import os

import numpy as np

FORMATS = {"ply": ".ply", "vtu": ".vtu", "vtk": ".vtk", "obj": ".obj", "stl": ".stl"}
KEEPS_ATTRIBUTES = {"ply", "vtu", "vtk"}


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
            point_data[k] = v.astype(np.int32) if v.dtype.kind in "iu" else v.astype(np.float32)
    m = meshio.Mesh(np.asarray(mesh.vertices, dtype=np.float64), cells, point_data=point_data)
    tmp = f"{path}.partial{FORMATS[fmt]}"
    kwargs = {"binary": True} if fmt == "ply" else {}
    meshio.write(tmp, m, file_format={"ply": "ply", "vtu": "vtu", "vtk": "vtk", "obj": "obj",
                                      "stl": "stl"}[fmt], **kwargs)
    os.replace(tmp, path)
    if metadata is not None:
        with open(f"{path}.json.partial", "w") as fh:
            json.dump(metadata, fh, indent=1, sort_keys=True)
        os.replace(f"{path}.json.partial", f"{path}.json")


def write_series(path, entries):
    """ParaView's JSON ``.series`` index: entries is [(file name, time in s), ...]."""
    doc = {"file-series-version": "1.0",
           "files": [{"name": name, "time": float(t)} for name, t in entries]}
    text = json.dumps(doc, indent=1)
    try:
        with open(path) as fh:
            if fh.read() == text:
                return  # unchanged: an up-to-date run touches no file
    except OSError:
        pass
    with open(f"{path}.partial", "w") as fh:
        fh.write(text)
    os.replace(f"{path}.partial", path)
