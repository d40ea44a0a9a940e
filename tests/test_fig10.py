"""Solenthaler 2007, Fig. 10: a kinematic block moved past two touching pairs of wax
blocks; only the pair heated as it passes melts and merges (scenes/fig10_moving_block.toml
at --scale 0.25; issue: heat and phase change)."""

from pathlib import Path

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

from melt_front import MeltFront
from solver_paths import solver_overrides

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "fig10_moving_block.toml"
# the scene's solver (auto: wcsph, the scene has elastic materials) in make test; dfsph,
# the incompressible solver, in make test-slow (issue 12: every outcome on both solvers),
# and dfsph with implicit elasticity (issue 13: each scene's outcome on the implicit path)
SOLVERS = ["auto", pytest.param("dfsph", marks=pytest.mark.slow),
           pytest.param("implicit", marks=pytest.mark.slow),
           pytest.param("corotated", marks=pytest.mark.slow)]  # issue 30


@pytest.mark.parametrize("solver", SOLVERS)
def test_only_the_heated_pair_merges(solver):
    """At the end nothing is liquid; the first two blocks are one body, the last two are
    two bodies, distinct from the first (counted from body_id), and none of them is
    frozen onto the grey block ("they do not stick to the moving block although they
    touch each other as it moves by"). The heated pair melts at one side's foot (Fig. 10):
    at the end of heating (0.4 s) each of its blocks keeps its top above 0.75 of its
    height and no particle melted above half of it (measured: tops 1.0, 0.99; fronts 0.29,
    0.37); the unheated pair does not melt. No block is carried or shoved by the grey one:
    each block's centre ends within 3 cm (half its width) of where it stood, along the
    track and across it (measured: 8 mm on auto's wcsph, 18 mm along the track on dfsph,
    whose kernel, twice the 1.1 cm spacing here, reaches across the 1.5 cm gap; carried,
    the pair moved 36 cm at --scale 0.5, and the unheated pair was shoved 27 cm here when
    it stood against a side wall)."""
    loaded = load_scene(SCENE, scale=0.25, overrides=solver_overrides(solver))
    model, st, bx = build(loaded)
    sol = Solver(model, st, bx)
    front = MeltFront(sol)
    start = np.array([st.x[:2, st.object_id == k].mean(axis=1) for k in range(1, 5)])
    sol.advance_to(0.4, on_step=front)   # the end of heating
    tops = [front.top(k) for k in (1, 2)]
    fronts = [front.front(k) for k in (1, 2)]
    sol.advance_to(loaded.scene.simulation.duration, on_step=front)
    print(f"\nat the end of heating the heated pair's tops {np.round(tops, 2).tolist()} H, "
          f"melt fronts {np.round(fronts, 2).tolist()} H")
    assert min(tops) >= 0.75 and max(fronts) <= 0.5
    assert front.melted(3) == 0.0 and front.melted(4) == 0.0
    ids = {o: set(st.body_id[st.object_id == o].tolist()) for o in range(1, 5)}
    moved = np.array([st.x[:2, st.object_id == k].mean(axis=1) for k in range(1, 5)]) - start
    grey = set(st.body_id[st.object_id == 0].tolist())
    print(f"\nbody ids per block at the end: {ids}, the grey block's {grey}; "
          f"centres moved (x, y) {np.round(moved * 1000, 1).tolist()} mm")
    assert np.abs(moved).max() < 0.03
    assert all((st.phase[st.object_id > 0] != 0))
    assert all(len(v) == 1 for v in ids.values())
    assert ids[1] == ids[2]
    assert len(ids[1] | ids[3] | ids[4]) == 3
    assert not grey & (ids[1] | ids[3] | ids[4])
