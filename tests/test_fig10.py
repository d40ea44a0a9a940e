"""Solenthaler 2007, Fig. 10: a kinematic block moved past two touching pairs of wax
blocks; only the pair heated as it passes melts and merges (scenes/fig10_moving_block.toml
at --scale 0.25; issue: heat and phase change)."""

from pathlib import Path

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "fig10_moving_block.toml"


def test_only_the_heated_pair_merges():
    """At the end nothing is liquid; the first two blocks are one body, the last two are
    two bodies, distinct from the first (counted from body_id)."""
    loaded = load_scene(SCENE, scale=0.25)
    model, st, bx = build(loaded)
    sol = Solver(model, st, bx)
    sol.advance_to(loaded.scene.simulation.duration)
    ids = {o: set(st.body_id[st.object_id == o].tolist()) for o in range(1, 5)}
    print(f"\nbody ids per block at the end: {ids}")
    assert all((st.phase[st.object_id > 0] != 0))
    assert all(len(v) == 1 for v in ids.values())
    assert ids[1] == ids[2]
    assert len(ids[1] | ids[3] | ids[4]) == 3
