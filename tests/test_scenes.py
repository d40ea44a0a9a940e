"""The shipped scenes (scenes/*.toml, benchmarks/*.toml): each loads, builds, holds the
particle counts its comments promise, and the elastic scenes do what their comments say.
"""

from pathlib import Path

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.neighbours.pair_list import neighbour_pairs
from sphpipe.sim.solver import Solver

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted((ROOT / "scenes").glob("*.toml")) + sorted((ROOT / "benchmarks").glob("*.toml"))

# particle counts promised in the scene comments (exact: lattice sampling is deterministic)
COUNTS = {
    "elastic_block_in_water": {"water": 32000, "block": 8000},
    "elastic_block_40k": {"block": 39304},
}


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_every_shipped_scene_builds(path):
    model, state, bx = build(load_scene(path))
    assert state.n > 0 and np.all(np.isfinite(state.x))
    names = [o.name for o in load_scene(path).scene.objects]
    for name, want in COUNTS.get(path.stem, {}).items():
        assert np.sum(state.object_id == names.index(name)) == want, name


def closest_between_objects(state, reach):
    """The least distance between particles of two different objects, if below ``reach``
    (m), else inf (pairs from the pair list's query, not all N^2 distances)."""
    x = state.x.T
    pairs = neighbour_pairs(x, reach)
    cross = pairs[state.object_id[pairs[:, 0]] != state.object_id[pairs[:, 1]]]
    if len(cross) == 0:
        return np.inf
    return float(np.sqrt(((x[cross[:, 0]] - x[cross[:, 1]]) ** 2).sum(axis=1)).min())


def test_elastic_elastic_scene_bodies_touch_but_stay_three():
    """Paper Fig. 8 right, about 3,000 particles (paper: 3,000). Over the first 0.3 s the
    stiff ball lands on the slab (they come within 1.5 spacings): no bond is made, three
    bodies remain, and no two objects come closer than half a spacing (elastic issue).
    Measured 0.58 spacings, between the two balls: lattice-sampled balls meet tip to tip,
    where a single particle of low number density carries no pressure until it is deep
    in; with the soft ball 6 cm higher (1.5 m/s at impact) they came within 0.48."""
    loaded = load_scene(ROOT / "scenes" / "elastic_elastic.toml")
    model, st, bx = build(loaded)
    assert abs(st.n / 3000 - 1) < 0.1
    sol = Solver(model, st, bx)
    bonds = sol.elastic.bonds.count
    s = model.spacing
    closest = np.inf
    sol.prime()
    while sol.time < 0.3:
        sol.step(sol.choose_dt())
        if sol.steps % 20 == 0:
            closest = min(closest, closest_between_objects(st, 2.0 * s))
    print(f"\nclosest particles of two objects: {closest / s:.2f} spacings")
    assert closest < 1.5 * s, "the ball must have landed"
    assert closest > 0.5 * s
    assert sol.elastic.bonds.count == bonds
    assert len(np.unique(st.body_id[st.body_id >= 0])) == 3


@pytest.mark.slow
def test_plastic_bar_scene_stays_bent():
    """scenes/plastic_bar.toml: after the ball's blow the bar's tip rests well below where
    it started (measured: 11 cm lower, still at 0.6-1.0 s) and the plastic strain stays
    within the plastic limit."""
    model, st, bx = build(load_scene(ROOT / "scenes" / "plastic_bar.toml"))
    sol = Solver(model, st, bx)
    bar = st.object_id == 0
    tip_pids = st.pid[bar & (st.x[0] > st.x[0, bar].max() - 0.5 * model.spacing)]
    z0 = st.x[2, np.isin(st.pid, tip_pids)].mean()
    late = []
    sol.prime()
    while sol.time < 1.0:
        sol.step(sol.choose_dt())
        if sol.time > 0.6:
            late.append(st.x[2, np.isin(st.pid, tip_pids)].mean())
    el = sol.elastic
    plastic = np.sqrt((el.eps_p[:3] ** 2).sum(axis=0) + 2 * (el.eps_p[3:] ** 2).sum(axis=0))
    drop = z0 - np.array(late)
    print(f"\ntip below its start over 0.6-1.0 s: {drop.min() * 1e3:.1f}-{drop.max() * 1e3:.1f} "
          f"mm; plastic strain up to {plastic.max():.4f}")
    assert drop.min() > 0.05 and drop.max() - drop.min() < 0.02
    assert plastic.max() <= 0.05 + 1e-12
