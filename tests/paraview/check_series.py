"""Open a mesh folder's surface.vtu.series in ParaView itself (pvpython) with the reader
ParaView picks for it, and check what a user would see: one time step per series entry,
triangles, and every vertex array (temperature, phase, object_id, velocity, Normals).
Run by `make paraview-check` (not part of `make test`: CI has no ParaView).

    pvpython --force-offscreen-rendering tests/paraview/check_series.py MESHES/surface.vtu.series
"""

import json
import os
import sys

from paraview.simple import OpenDataFile, servermanager

ARRAYS = {"temperature", "phase", "object_id", "velocity", "Normals"}


def main(path):
    with open(path) as fh:
        entries = json.load(fh)["files"]
    src = OpenDataFile(os.path.abspath(path))
    steps = list(src.TimestepValues)
    problems = []
    if len(steps) != len(entries):
        problems.append(f"{len(steps)} time steps, expected {len(entries)}")
    for t in (steps[0], steps[-1]) if steps else (0.0,):
        src.UpdatePipeline(t)
        data = servermanager.Fetch(src)
        names = {data.GetPointData().GetArrayName(i)
                 for i in range(data.GetPointData().GetNumberOfArrays())}
        if data.GetNumberOfCells() == 0:
            problems.append(f"t = {t}: no cells")
        if not ARRAYS <= names:
            problems.append(f"t = {t}: arrays {sorted(names)} lack {sorted(ARRAYS - names)}")
    if problems:
        print(f"FAIL {path} ({src.GetXMLName()}): " + "; ".join(problems))
        return 1
    print(f"ok {path}: ParaView's {src.GetXMLName()} reads {len(steps)} time steps with "
          f"{len(ARRAYS)} vertex arrays")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
