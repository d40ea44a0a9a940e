"""Objects with a release time (the simple emitter of Figs. 12-13): they hang in place
until then and fall freely after (the centroid of a blob in free fall follows
g (t - t0)^2 / 2: its internal forces sum to zero)."""

import numpy as np
import pytest

from sphpipe.scene import SceneError, load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

SCENE = """\
name = "release"

[simulation]
duration = 0.2
particle_spacing = 0.01

[container]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.2, 0.4]

[materials.water]
rest_density = 1000.0
gas_constant = 400.0

[[objects]]
name = "blob"
shape = "sphere"
material = "water"
center = [0.1, 0.1, 0.3]
radius = 0.03
release_time = {t0}
velocity = [0.5, 0.0, 0.0]
{extra}"""


def test_a_blob_hangs_until_its_release_then_falls(tmp_path):
    path = tmp_path / "release.toml"
    path.write_text(SCENE.format(t0=0.05, extra=""), encoding="utf-8")
    # exact ballistic fall (to 1e-3): WCSPH's kick-drift-kick (tests/test_dfsph.py has
    # DFSPH's semi-implicit Euler, exact to its own g/2 sum dt^2)
    model, st, bx = build(load_scene(path, overrides=['simulation.solver="wcsph"']))
    sol = Solver(model, st, bx)
    c0 = st.x.mean(axis=1)
    sol.advance_to(0.05)
    assert np.allclose(st.x.mean(axis=1), c0, atol=1e-15)
    sol.advance_to(0.15)
    c1 = st.x.mean(axis=1)
    fall = c0[2] - c1[2]
    want = 0.5 * 9.81 * 0.1**2
    print(f"\nfell {fall * 1e3:.3f} mm in the 0.1 s after its release (g t^2/2 = "
          f"{want * 1e3:.3f} mm), moved {(c1[0] - c0[0]) * 1e3:.3f} mm sideways (50 expected)")
    assert fall == pytest.approx(want, rel=1e-3)
    assert c1[0] - c0[0] == pytest.approx(0.05, rel=1e-3)


def test_a_fixed_object_cannot_have_a_release_time(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(SCENE.format(t0=0.05, extra="fixed = true\n"), encoding="utf-8")
    with pytest.raises(SceneError, match=r"objects\[0\]\.release_time"):
        load_scene(path)
