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

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "fig10_moving_block.toml"
# the scene's solver (auto: wcsph, the scene has elastic materials) in make test; dfsph,
# the incompressible solver, in make test-slow (issue 12: every outcome on both solvers)
SOLVERS = ["auto", pytest.param("dfsph", marks=pytest.mark.slow)]


@pytest.mark.parametrize("solver", SOLVERS)
def test_only_the_heated_pair_merges(solver):
    """At the end nothing is liquid; the first two blocks are one body, the last two are
    two bodies, distinct from the first (counted from body_id). The heated pair melts at
    its foot (Fig. 10): at the end of heating (0.4 s) each of its blocks keeps its top
    above 0.75 of its height and no particle melted above half of it (measured: tops 0.86,
    0.84; fronts 0.28 to 0.40 from run to run); the unheated pair does not melt."""
    loaded = load_scene(SCENE, scale=0.25, overrides=[f'simulation.solver="{solver}"'])
    model, st, bx = build(loaded)
    sol = Solver(model, st, bx)
    front = MeltFront(sol)
    sol.advance_to(0.4, on_step=front)   # the end of heating
    tops = [front.top(k) for k in (1, 2)]
    fronts = [front.front(k) for k in (1, 2)]
    sol.advance_to(loaded.scene.simulation.duration, on_step=front)
    print(f"\nat the end of heating the heated pair's tops {np.round(tops, 2).tolist()} H, "
          f"melt fronts {np.round(fronts, 2).tolist()} H")
    assert min(tops) >= 0.75 and max(fronts) <= 0.5
    assert front.melted(3) == 0.0 and front.melted(4) == 0.0
    ids = {o: set(st.body_id[st.object_id == o].tolist()) for o in range(1, 5)}
    print(f"\nbody ids per block at the end: {ids}")
    assert all((st.phase[st.object_id > 0] != 0))
    assert all(len(v) == 1 for v in ids.values())
    assert ids[1] == ids[2]
    assert len(ids[1] | ids[3] | ids[4]) == 3
