"""Open sphpipe's outputs in ParaView itself (pvpython, Debian's python3-paraview) with the
readers ParaView picks by default, and check what a user would see. Run by
`make paraview-check` (not part of `make test`: CI has no ParaView).

    pvpython --force-offscreen-rendering tests/paraview/check_outputs.py RUN.xdmf
    pvpython --force-offscreen-rendering tests/paraview/check_outputs.py MESHES/surface.vtu.series

- a frame file's ``.xdmf``: one vertex cell per particle, every per-particle array, one
  time step per frame. The expected counts are the file's own: its number of timed grids
  and the particle count its first grid declares (ParaView showed 0 cells before the
  topology named its connectivity);
- a ``surface.vtu.series``: one time step per entry, triangles, every vertex array.
"""

import json
import os
import sys
import xml.etree.ElementTree as ET

from paraview.simple import OpenDataFile, servermanager

PARTICLE_ARRAYS = {"velocity", "density", "pressure", "temperature", "phase", "object_id",
                   "body_id", "strain"}
SURFACE_ARRAYS = {"temperature", "phase", "object_id", "velocity", "Normals"}


def check(path, steps_expected, arrays, cells_ok):
    """Open ``path``; compare its time steps, arrays and (``cells_ok(data)`` -> problem
    text or None) cells at its first and last step. Returns the exit code."""
    src = OpenDataFile(os.path.abspath(path))  # (relative paths confuse its HDF5 lookup)
    reader = src.GetXMLName()
    steps = list(src.TimestepValues)
    problems = []
    if len(steps) != steps_expected:
        problems.append(f"{len(steps)} time steps, expected {steps_expected}")
    for t in (steps[0], steps[-1]) if steps else (0.0,):
        src.UpdatePipeline(t)  # (paraview.simple's UpdatePipeline takes time=0.0 as no time)
        data = servermanager.Fetch(src)
        if data.IsA("vtkMultiBlockDataSet"):
            data = data.GetBlock(0)
        names = {data.GetPointData().GetArrayName(i)
                 for i in range(data.GetPointData().GetNumberOfArrays())}
        bad = cells_ok(data)
        if bad:
            problems.append(f"t = {t}: {bad}")
        if not arrays <= names:
            problems.append(f"t = {t}: arrays {sorted(names)} lack {sorted(arrays - names)}")
    if problems:
        print(f"FAIL {path} ({reader}): " + "; ".join(problems))
        return 1
    print(f"ok {path}: ParaView's {reader} reads {len(steps)} time steps with "
          f"{len(arrays)} arrays")
    return 0


def main(path):
    if path.endswith(".series"):
        with open(path) as fh:
            entries = json.load(fh)["files"]
        return check(path, len(entries), SURFACE_ARRAYS,
                     lambda d: None if d.GetNumberOfCells() else "no cells")
    root = ET.parse(path).getroot()
    frames = len(list(root.iter("Time")))
    particles = int(next(root.iter("Topology")).get("NumberOfElements"))

    def cells(d):
        if d.GetNumberOfPoints() != particles or d.GetNumberOfCells() != particles:
            return (f"{d.GetNumberOfPoints()} points, {d.GetNumberOfCells()} cells, "
                    f"expected {particles} of each")
        return None

    return check(path, frames, PARTICLE_ARRAYS, cells)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
