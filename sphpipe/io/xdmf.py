"""XDMF 3 index beside a frame file, so ParaView opens the particles as a time series.

ParaView (and VisIt) read ``run.xdmf`` with the "XDMF Reader" and take the heavy data
from ``run.h5`` by reference: one Polyvertex grid per frame in a temporal collection,
with every per-particle dataset as a point attribute, plus the static wall particles as
a second grid. Only names and shapes are read from the HDF5 file, no data is copied.
"""

import os
import xml.etree.ElementTree as ET

import h5py

from .atomic import atomic_path
from .frames import VERTEX_INDEX

# HDF5 dtype kind/size -> XDMF NumberType, Precision
_TYPES = {("f", 4): ("Float", "4"), ("f", 8): ("Float", "8"), ("i", 1): ("Char", "1"),
          ("i", 4): ("Int", "4"), ("i", 8): ("Int", "8"), ("u", 1): ("UChar", "1"),
          ("u", 4): ("UInt", "4")}


def xdmf_path(h5_path):
    return os.path.splitext(str(h5_path))[0] + ".xdmf"


def _item(parent, h5name, ds):
    kind, size = ds.dtype.kind, ds.dtype.itemsize
    number, precision = _TYPES[(kind, size)]
    it = ET.SubElement(parent, "DataItem", Dimensions=" ".join(map(str, ds.shape)),
                       NumberType=number, Precision=precision, Format="HDF")
    it.text = f"{h5name}:{ds.name}"
    return it


def _grid(parent, name, h5name, group, time=None, index=None):
    """A Uniform grid of one vertex cell per particle; ``index`` is the dataset 0..n-1 that
    gives the cells' connectivity (ParaView's Xdmf3 reader makes no cells without it;
    frame files older than it get the topology alone, which VTK's Xdmf2 reader reads)."""
    pos = group["position"]
    n = pos.shape[0]
    g = ET.SubElement(parent, "Grid", Name=name, GridType="Uniform")
    if time is not None:
        ET.SubElement(g, "Time", Value=repr(float(time)))
    top = ET.SubElement(g, "Topology", TopologyType="Polyvertex", NumberOfElements=str(n),
                        NodesPerElement="1")
    if index is not None and index.shape == (n,):
        _item(top, h5name, index)
    geo = ET.SubElement(g, "Geometry", GeometryType="XYZ")
    _item(geo, h5name, pos)
    for key in group:
        ds = group[key]
        if (key in ("position", VERTEX_INDEX) or not isinstance(ds, h5py.Dataset)
                or ds.shape[0] != n):
            continue  # per-particle datasets only (not the per-body group)
        kind = "Vector" if ds.ndim == 2 and ds.shape[1] == 3 else "Scalar"
        a = ET.SubElement(g, "Attribute", Name=key, AttributeType=kind, Center="Node")
        _item(a, h5name, ds)
    return g


def write_xdmf(h5_path):
    """Write ``<name>.xdmf`` next to ``h5_path`` (atomically) and return its path."""
    out = xdmf_path(h5_path)
    h5name = os.path.basename(str(h5_path))
    root = ET.Element("Xdmf", Version="3.0")
    dom = ET.SubElement(root, "Domain")
    with h5py.File(h5_path, "r") as f:
        series = ET.SubElement(dom, "Grid", Name="particles", GridType="Collection",
                               CollectionType="Temporal")
        index = f["particles"].get(VERTEX_INDEX) if "particles" in f else None
        for name in sorted(f["frames"], key=int):
            g = f["frames"][name]
            _grid(series, f"frame_{name}", h5name, g, time=g.attrs["time"], index=index)
        if "boundary" in f and f["boundary/position"].shape[0]:
            _grid(dom, "boundary", h5name, f["boundary"], index=f["boundary"].get(VERTEX_INDEX))
    ET.indent(root)
    with atomic_path(out) as tmp:
        ET.ElementTree(root).write(tmp, encoding="utf-8", xml_declaration=True)
    return out
