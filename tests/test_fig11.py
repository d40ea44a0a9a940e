"""Solenthaler 2007, Fig. 11: a cold rigid bunny dropped into hot liquid melts
(scenes/fig11_bunny_melt.toml at --scale 0.35: 148 bunny particles in 1,350 of pool;
issue: heat and phase change)."""

from pathlib import Path

import numpy as np

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "fig11_bunny_melt.toml"


def test_the_rigid_bunny_melts_in_hot_liquid():
    """The bunny loses solid particles over time (its solid share never rises, sampled
    every 0.25 s) and is all liquid, with no rigid body left, by the end of the scene
    (3 s; measured: all liquid at about 2 s). The pool stays above t_melt: the mixed
    temperature is 352 K."""
    model, st, bx = build(load_scene(SCENE, scale=0.35))
    sol = Solver(model, st, bx)
    bunny = st.object_id == 0
    shares = [float(np.mean(st.phase[bunny] != 0))]
    t = 0.0
    while t < 3.0 - 1e-9:
        t += 0.25
        sol.advance_to(t)
        bunny = st.object_id == 0
        shares.append(float(np.mean(st.phase[bunny] != 0)))
    print(f"\nsolid share of the bunny every 0.25 s: {np.round(shares, 2)}")
    assert shares[0] == 1.0
    assert np.all(np.diff(shares) <= 0.0)
    assert 0.0 < shares[4] < 1.0, "it must melt over time, not at once"
    assert shares[-1] == 0.0 and sol.rigid.count == 0
