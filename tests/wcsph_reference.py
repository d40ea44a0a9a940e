"""Write the WCSPH regression frames (tests/test_wcsph_regression.py) into a folder:

    python tests/wcsph_reference.py OUT_DIR

Runs every case in this one process; the test runs it with an empty Numba cache, as the
references were made (code compiled cold and code loaded from Numba's cache were
measured to differ in the last bit of a few velocities: both are valid, only one is
the reference).
"""

import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np

from sphpipe.scene import load_scene
from sphpipe.sim.run import simulate

# (scene, scale, duration, overrides that give the scene as it was on the reference
# commit: fig09 was retuned since, with a shorter heating and surface tension on its wax)
FIG09_AS_IT_WAS = ("materials.rigid_wax.surface_tension=0",
                   "materials.elastic_wax.surface_tension=0",
                   "heat_sources.heated_ground.schedule=[[0.0, 0.4]]",
                   "heat_sources.cooling.schedule=[[0.4, 100.0]]")
CASES = [("dam_break", 0.4, 0.1, ()), ("rigid_elastic", 0.5, 0.1, ()),
         ("fig09_melt_merge", 0.25, 0.3, FIG09_AS_IT_WAS)]
DATASETS = ("position", "velocity", "temperature", "phase", "body_id", "density",
            "pressure", "strain")


def write(out_dir, overrides=()):
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    root = Path(__file__).resolve().parents[1]
    for name, scale, duration, as_it_was in CASES:
        loaded = load_scene(root / "scenes" / f"{name}.toml", scale=scale,
                            overrides=[f"simulation.duration={duration}", *as_it_was,
                                       *overrides])
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / f"{name}.h5"
            result = simulate(loaded, path)
            if result.error:
                raise SystemExit(result.error)
            data = {}
            with h5py.File(path) as f:
                for k in sorted(f["frames"]):
                    g = f["frames"][k]
                    for ds in DATASETS:
                        data[f"{k}/{ds}"] = g[ds][:]
                    data[f"{k}/steps"] = np.array(g.attrs["step"])
        np.savez_compressed(out_dir / f"{name}.npz", **data)


if __name__ == "__main__":
    write(sys.argv[1], sys.argv[2:])
