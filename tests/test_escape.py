"""Splashes over the walls of an open tank (boundary.retire_escaped).

A blob thrown over a wall must not stop the run as a "leak": it falls outside the
tank and is fixed on the ground (phase 3). A particle outside the walls that did not
go over them is still a leak and stops the run.
"""

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import BlowUp, Solver

SCENE = """
name = "throw"
[simulation]
duration = 0.6
particle_spacing = 0.02
[container]
min = [0.0, 0.0, 0.0]
max = [0.3, 0.2, 0.1]
open_top = true
[materials.water]
rest_density = 1000.0
gas_constant = 400.0
[[objects]]
name = "blob"
shape = "box"
material = "water"
min = [0.04, 0.04, 0.02]
max = [0.14, 0.14, 0.08]
velocity = [2.5, 0.0, 2.5]
"""


def _solver(tmp_path, text=SCENE):
    p = tmp_path / "s.toml"
    p.write_text(text)
    model, st, walls = build(load_scene(p))
    return model, st, Solver(model, st, walls)


def test_blob_thrown_over_the_wall_lands_outside_and_is_fixed(tmp_path):
    model, st, solver = _solver(tmp_path)
    m0 = st.mass.sum()
    solver.advance_to(0.6)  # ballistic: over the x = 0.3 m wall by 0.1 s, apex ~0.37 m, lands ~0.55 s
    x = st.in_output_order("x")
    phase = st.in_output_order("phase")
    v = st.in_output_order("v")
    out = x[:, 0] > model.hi[0] + model.h
    assert out.sum() > 0.5 * st.n  # most of the blob went over
    fixed = phase == 3
    assert solver.fixed == fixed.sum() > 0
    # fixed particles rest on the floor's level outside the tank, with zero velocity
    assert np.all(out[fixed])
    assert np.allclose(x[fixed, 2], model.lo[2] + 0.5 * model.spacing)
    assert np.all(v[fixed] == 0.0)
    assert np.all(np.isfinite(x))
    assert st.mass.sum() == m0


def test_particle_outside_the_walls_below_their_top_is_a_leak(tmp_path):
    model, st, solver = _solver(tmp_path, SCENE.replace("[2.5, 0.0, 2.5]", "[0.0, 0.0, 0.0]"))
    solver.prime()
    st.x[:, 0] = [-0.1, 0.1, 0.05]  # outside the x = 0 wall, below its top (0.1 m)
    with pytest.raises(BlowUp, match="left the container"):
        solver.advance_to(0.01)


def test_a_splash_drifting_out_over_the_wall_top_as_it_drops_back_has_escaped():
    """The full-scale dam break's run-up jet rose over the far wall, drifted out through
    y = 0 above it and crossed the leak margin (h) 0.7 mm below the wall's top edge on
    its way down: it went over the wall, not through it. Within h below the edge it is a
    splash; deeper down, outside the walls, it is still a leak."""
    from sphpipe.sim.fluid.boundary import retire_escaped
    from sphpipe.sim.integrate import motion_extremes

    lo, hi, h, s = np.zeros(3), np.array([0.5832, 0.1458, 0.4374]), 0.0108, 0.0054
    y = lo[1] - 1.03 * h
    x = np.array([[0.5826, 0.5826, 0.3], [y, y, 0.07], [hi[2] - 0.0007, hi[2] - 1.5 * h, 0.2]])
    v = np.zeros((3, 3))
    a = np.zeros((3, 3))
    movable = np.ones(3, dtype=np.bool_)
    phase = np.zeros(3, dtype=np.int8)
    escaped = np.zeros(3, dtype=np.bool_)
    waiting = np.zeros(3, dtype=np.bool_)
    assert retire_escaped(x, v, a, movable, phase, escaped, lo, hi, h, s, True) == 0
    assert escaped.tolist() == [True, False, False]
    # the leak check passes the splash and stops at the one outside below the band
    assert motion_extremes(x, v, a, lo, hi, h, True, escaped, waiting)[3] == 1
    # a closed tank has no splashes: the same particle there is a leak
    escaped[:] = False
    retire_escaped(x, v, a, movable, phase, escaped, lo, hi, h, s, False)
    assert not escaped.any()
