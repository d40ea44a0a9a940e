"""Solenthaler 2007, Fig. 1: merging and splitting through melting and refreezing, on the
shipped scenes at --scale 0.25 (a few hundred particles); bodies are counted from
body_id as the frames carry it (issue: heat and phase change)."""

from pathlib import Path

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

from melt_front import MeltFront
from solver_paths import solver_overrides

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def run(name, t_end, overrides=(), heat_end=None):
    """Run scene ``name`` at --scale 0.25 to ``t_end``: (bodies at the start, bodies at the
    end, liquid share at the end, the solver, the melt front (tests/melt_front.py) and the
    first block's top at ``heat_end``)."""
    model, st, bx = build(load_scene(SCENES / f"{name}.toml", scale=0.25, overrides=overrides))
    sol = Solver(model, st, bx)
    sol.prime()
    front = MeltFront(sol)

    def bodies():
        return len(set(st.body_id[(st.body_id >= 0) & (st.phase != 0)].tolist()))

    start = bodies()
    top = None
    if heat_end is not None:
        sol.advance_to(heat_end, on_step=front)
        top = front.top(0)
    sol.advance_to(t_end, on_step=front)
    return start, bodies(), float(np.mean(st.phase == 0)), sol, front, top


@pytest.mark.parametrize("heated,solver", [
    (True, "auto"), (False, "auto"), (True, "dfsph"),
    # 10-40 s: kept for `make test-slow` (make test stays under 10 minutes from cold)
    pytest.param(True, "implicit", marks=pytest.mark.slow),
    pytest.param(True, "corotated", marks=pytest.mark.slow)],  # issue 30
    ids=["heated", "not_heated", "heated_dfsph", "heated_implicit", "heated_corotated"])
def test_fig01_merge(heated, solver):
    """Two touching blocks, the floor under one heated (0-0.25 s) then the floor cooled:
    one body at 2.5 s, nothing liquid. Heated, the left block melts at its foot and keeps
    most of its height (Fig. 1: the solid melts at the foot and touches the other there):
    at the end of heating its top is above 0.75 of its height and no particle melted above
    half of it (measured: top 0.88, front 0.25, 40% of it melted, on WCSPH). Not heated (the hot plate set to 290 K): still two
    bodies, since bonds are never made by contact. ``auto`` runs these elastic blocks on
    WCSPH; the heated case also runs on DFSPH (melt, flow and refreeze through its
    solve, elastic particles responding inside it), and on DFSPH with implicit
    elasticity (issue 13: the outcome as on the explicit path, at 1 ms steps)."""
    over = solver_overrides(solver)
    if not heated:
        over += ("heat_sources.hot_plate_under_left.temperature=290.0",)
    start, end, liquid, sol, front, top = run("fig01_merge", 2.5, over, heat_end=0.25)
    print(f"\nheated={heated}: {start} bodies -> {end}, liquid at the end {liquid:.2f}, "
          f"melted {sol.phase_change.melted} and froze {sol.phase_change.frozen} times; at "
          f"the end of heating the left block's top {top:.2f} H, melt front {front.front(0):.2f} H, "
          f"{front.melted(0):.2f} of it melted")
    assert start == 2
    assert liquid == 0.0
    assert end == (1 if heated else 2)
    if heated:
        assert sol.phase_change.melted > 0 and sol.phase_change.frozen > 0
        assert top >= 0.75 and front.front(0) <= 0.5 and front.melted(0) >= 0.1


@pytest.mark.parametrize("solver", ["auto", "implicit",
                                    pytest.param("corotated", marks=pytest.mark.slow)])
def test_fig01_split(solver):
    """A block hanging from a heated clamp drops when the wax in the clamp melts; after
    cooling, the clamp's wax and the fallen block are two bodies (also with implicit
    elasticity, issue 13)."""
    start, end, liquid, sol, _, _ = run("fig01_split", 2.5, solver_overrides(solver))
    st = sol.state
    print(f"\n{start} body -> {end}, liquid at the end {liquid:.2f}; lowest particle "
          f"{st.x[2].min():.3f} m")
    assert start == 1
    assert liquid == 0.0
    assert end == 2
    assert st.x[2].min() < 0.02, "the block must have fallen to the floor"
