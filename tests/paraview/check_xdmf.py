"""Open a frame file's .xdmf in ParaView itself (pvpython, Debian's python3-paraview) with
the reader ParaView picks by default, and check what a user would see: one vertex cell
per particle, every per-particle array, one time step per frame. Run by
`make paraview-check` (not part of `make test`: CI has no ParaView).

    pvpython --force-offscreen-rendering tests/paraview/check_xdmf.py RUN.xdmf

The expected counts are the file's own: its number of timed grids and the particle count
its first grid declares (ParaView showed 0 cells before the topology named its
connectivity).
"""

import os
import sys
import xml.etree.ElementTree as ET

from paraview.simple import OpenDataFile, servermanager

ARRAYS = {"velocity", "density", "pressure", "temperature", "phase", "object_id", "body_id",
          "strain"}


def main(path, frames, particles):
    src = OpenDataFile(os.path.abspath(path))  # (relative paths confuse its HDF5 lookup)
    reader = src.GetXMLName()
    steps = list(src.TimestepValues)
    problems = []
    if len(steps) != frames:
        problems.append(f"{len(steps)} time steps, expected {frames}")
    for t in (steps[0], steps[-1]) if steps else (0.0,):
        src.UpdatePipeline(t)  # (paraview.simple's UpdatePipeline takes time=0.0 as no time)
        data = servermanager.Fetch(src)
        if data.IsA("vtkMultiBlockDataSet"):
            data = data.GetBlock(0)
        names = {data.GetPointData().GetArrayName(i)
                 for i in range(data.GetPointData().GetNumberOfArrays())}
        if data.GetNumberOfPoints() != particles or data.GetNumberOfCells() != particles:
            problems.append(f"t = {t}: {data.GetNumberOfPoints()} points, "
                            f"{data.GetNumberOfCells()} cells, expected {particles} of each")
        if not ARRAYS <= names:
            problems.append(f"t = {t}: arrays {sorted(names)} lack {sorted(ARRAYS - names)}")
    if problems:
        print(f"FAIL {path} ({reader}): " + "; ".join(problems))
        return 1
    print(f"ok {path}: ParaView's {reader} reads {len(steps)} time steps of {particles} "
          f"points and {particles} vertex cells with {len(ARRAYS)} arrays")
    return 0


if __name__ == "__main__":
    root = ET.parse(sys.argv[1]).getroot()
    frames = len(list(root.iter("Time")))
    particles = int(next(root.iter("Topology")).get("NumberOfElements"))
    sys.exit(main(sys.argv[1], frames, particles))
