"""Solenthaler 2007, Fig. 14: a cold kinematic chocolate bunny dipped into hot chocolate
is coated after a short dip and melts in a long one (scenes/fig14_chocolate_bunny.toml
at --scale 0.35, 148 bunny particles, on `auto`'s solver for it, wcsph: its chocolate
softens between 305 and 310 K; on dfsph, in make test-slow, the short dip at --scale
0.5, 423 bunny particles, where its coating is a few dozen particles: at 0.35 it is 3,
too few to count on; issue: heat and phase change)."""

from pathlib import Path

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

from solver_paths import solver_overrides

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "fig14_chocolate_bunny.toml"
LONG = ("objects.bunny.path=[[0,0,0,0],[0.3,0,0,-0.09],[3.3,0,0,-0.09],[3.6,0,0,0]]",
        "simulation.duration=4.0")


def dip(overrides=(), scale=0.35):
    loaded = load_scene(SCENE, scale=scale, overrides=overrides)
    model, st, bx = build(loaded)
    sol = Solver(model, st, bx)
    bunny = np.isin(st.pid, st.pid[st.object_id == 0])
    own = np.sort(st.pid[bunny])
    sol.advance_to(loaded.scene.simulation.duration)
    rb = sol.rigid
    carried = np.isin(st.rigid_id, np.flatnonzero(rb.driven))  # moving on the path
    mine = np.isin(st.pid, own)
    return len(own), int(np.sum(mine & (st.phase != 0))), int(np.sum(carried & ~mine))


@pytest.mark.parametrize("solver,scale", [
    ("auto", 0.35), pytest.param("dfsph", 0.5, marks=pytest.mark.slow),
    # issue 30; at --scale 0.35 every dfsph path coats under 3% (measured: explicit 3,
    # implicit 4, corotated 4 of 148), a resolution effect of the liquid solver
    pytest.param("corotated", 0.5, marks=pytest.mark.slow)])
def test_a_short_dip_coats_the_bunny(solver, scale):
    """0.2 s in the chocolate: almost all of the bunny is still solid (90% at least) and
    chocolate has frozen onto it and come out with it on the path, 3% of the bunny's at
    least (measured: wcsph at --scale 0.35, 144 of 148 solid, a coating of 8, 5.4%; dfsph
    at --scale 0.5, 414 of 423 solid, a coating of 26, 6.1%; corotated at --scale 0.5,
    414 solid, 37, 8.7%)."""
    n, solid, coat = dip(solver_overrides(solver), scale)
    print(f"\nshort dip: {solid}/{n} of the bunny solid, coating of {coat} particles")
    assert solid >= 0.9 * n
    assert coat >= 0.03 * n


def test_a_long_dip_melts_the_bunny():
    """3 s in the chocolate: the bunny loses a good part of its solid (measured: 65% left,
    96 of 148 on wcsph, auto's solver for the scene; 97 on dfsph; the ears stay above
    the surface) and what comes out carries no coating."""
    n, solid, coat = dip(LONG)
    print(f"\nlong dip: {solid}/{n} of the bunny solid, coating of {coat} particles")
    assert solid <= 0.8 * n
    assert coat == 0
