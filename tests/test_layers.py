"""Layer direction: the simulation, scene, surface and io layers import neither the
renderer nor the command line's libraries (click, PyVista), so a worker that only
simulates or reconstructs loads none of them."""

import os
import subprocess
import sys

PROBE = """
import importlib, pkgutil, sys
names = []
for pkg in ("surface", "sim", "scene", "io"):
    p = importlib.import_module("sphpipe." + pkg)
    names += [m.name for m in pkgutil.walk_packages(p.__path__, p.__name__ + ".")]
for n in names:
    importlib.import_module(n)
print(len(names))
print(" ".join(sorted(n for n in sys.modules
                      if n.split(".")[0] in ("click", "pyvista", "vtk", "vtkmodules")
                      or n.startswith(("sphpipe.render", "sphpipe.cli")))))
"""


def test_lower_layers_import_no_renderer_and_no_cli():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         env=env, cwd=root, check=True).stdout.splitlines()
    assert int(out[0]) > 30, "the probe found the modules"
    assert out[1:] == [""], f"loaded by the lower layers: {out[1:]}"
