"""Solenthaler 2007, Fig. 9: rigid and elastic blocks on a heated ground melt at the foot
and, once cooling is on, freeze into one object with rigid and elastic parts
(scenes/fig09_melt_merge.toml at --scale 0.25; issue: heat and phase change)."""

from pathlib import Path

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import PHASE_ELASTIC, PHASE_RIGID, build
from sphpipe.sim.solver import Solver

from melt_front import MeltFront
from solver_paths import solver_overrides

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "fig09_melt_merge.toml"
# the scene's solver (auto: wcsph, the scene has elastic materials) in make test; dfsph,
# the incompressible solver, in make test-slow (issue 12: every outcome on both solvers),
# and dfsph with implicit elasticity (issue 13: each scene's outcome on the implicit path)
SOLVERS = ["auto", pytest.param("dfsph", marks=pytest.mark.slow),
           pytest.param("implicit", marks=pytest.mark.slow),
           pytest.param("corotated", marks=pytest.mark.slow)]  # issue 30


@pytest.mark.parametrize("solver", SOLVERS)
def test_rigid_and_elastic_blocks_refreeze_as_one_mixed_object(solver):
    """Three bodies (rigid, elastic, rigid) at the start; at the end nothing is liquid and
    one body remains, holding rigid and elastic particles, with the rigid parts moving
    as rigid bodies inside it. The blocks melt at the foot (Fig. 9): at the end of heating
    (0.16 s) each block's top is above 0.75 of its height and no particle melted above half
    of it (measured: tops 0.84, 0.87, 0.84; fronts 0.23, 0.14, 0.23)."""
    loaded = load_scene(SCENE, scale=0.25, overrides=solver_overrides(solver))
    model, st, bx = build(loaded)
    sol = Solver(model, st, bx)
    start = len(set(st.body_id[st.body_id >= 0].tolist()))
    front = MeltFront(sol)
    sol.advance_to(0.16, on_step=front)   # the end of heating
    tops = [front.top(k) for k in range(3)]
    fronts = [front.front(k) for k in range(3)]
    most_liquid = float(np.mean(st.phase == 0))
    t = 0.16
    while t < loaded.scene.simulation.duration - 1e-9:
        t = min(t + 0.1, loaded.scene.simulation.duration)
        sol.advance_to(t, on_step=front)
        most_liquid = max(most_liquid, float(np.mean(st.phase == 0)))
    solid = st.phase != 0
    bodies = set(st.body_id[solid].tolist())
    kinds = set(st.phase[solid].tolist())
    print(f"\n{start} bodies -> {len(bodies)}; most liquid {most_liquid:.2f}; phases in it "
          f"{sorted(kinds)}; rigid bodies {sol.rigid.count}; at the end of heating tops "
          f"{np.round(tops, 2).tolist()} H, melt fronts {np.round(fronts, 2).tolist()} H")
    assert min(tops) >= 0.75 and max(fronts) <= 0.5
    assert start == 3
    assert most_liquid > 0.1
    assert np.all(solid)
    assert len(bodies) == 1
    assert kinds == {PHASE_ELASTIC, PHASE_RIGID}
    assert sol.rigid.count >= 1
