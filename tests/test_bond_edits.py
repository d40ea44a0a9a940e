"""Bond-table edits that went wrong (issue 18): a broken elastic-rigid bond removed on one
side only, freezing particles with more than 64 solid neighbours losing the rest
uncounted, and coincident particles bonded with a reference vector of length 0.
"""

import numpy as np

from sphpipe.scene import load_scene
from sphpipe.sim.solids import bonds
from sphpipe.sim.solids import elastic
from sphpipe.sim.thermal import phase
from sphpipe.sim.model import PHASE_ELASTIC, PHASE_RIGID, build
from sphpipe.sim.neighbours.pair_list import points_list
from sphpipe.sim.solver import Solver

SCENE = """\
name = "pull"

[simulation]
duration = 0.1
fps = 10
particle_spacing = 0.01
gravity = [0.0, 0.0, 0.0]
solver = "wcsph"

[container]
min = [0.0, 0.0, 0.0]
max = [0.3, 0.2, 0.2]

[materials.steel]
rest_density = 3000.0
gas_constant = 1000.0
phase = "rigid"

[materials.jelly]
rest_density = 1000.0
gas_constant = 1000.0
phase = "elastic"
youngs_modulus = 2e4
fracture_limit = 1.2

[[objects]]
name = "anchor"
shape = "box"
material = "steel"
min = [0.02, 0.06, 0.06]
max = [0.06, 0.10, 0.10]
fixed = true

[[objects]]
name = "bar"
shape = "box"
material = "jelly"
min = [0.06, 0.06, 0.06]
max = [0.10, 0.10, 0.10]
velocity = [2.0, 0.0, 0.0]
bonded_to = ["anchor"]
"""


def test_a_broken_elastic_rigid_bond_is_removed_on_both_sides(tmp_path):
    """An elastic bar bonded to a fixed rigid anchor and thrown off it at 2 m/s: the
    join stretches past fracture_limit and breaks. Every remaining bond must be active
    from both ends, no bond may join the two objects, and they become two bodies (before
    the fix the rigid side kept its slots: the anchor still held the bar)."""
    path = tmp_path / "pull.toml"
    path.write_text(SCENE, encoding="utf-8")
    model, state, bx = build(load_scene(path))
    sol = Solver(model, state, bx)
    b = sol.elastic.bonds
    phase_of = sol.state.in_output_order("phase")
    obj = sol.state.in_output_order("object_id")
    owner = np.repeat(np.arange(len(b.offsets) - 1), np.diff(b.offsets))
    cross = (obj[owner] != obj[np.maximum(b.nbr, 0)]) & b.active
    assert cross.sum() > 0, "the two objects start bonded"
    assert set(phase_of[owner[cross]]) == {PHASE_ELASTIC, PHASE_RIGID}
    sol.advance_to(0.05)
    assert sol.broken_bonds > 0
    act = b.active
    assert np.array_equal(act[np.flatnonzero(act)], act[b.rev[np.flatnonzero(act)]]), \
        "a bond active from one end only"
    cross = (obj[owner] != obj[np.maximum(b.nbr, 0)]) & act
    assert cross.sum() == 0, f"{cross.sum()} bond slots still join the bar to the anchor"
    body = sol.state.in_output_order("body_id")
    assert set(body[obj == 0]).isdisjoint(set(body[obj == 1]))


def _lattice(n, s):
    idx = np.array(np.meshgrid(*[np.arange(n)] * 3, indexing="ij")).reshape(3, -1)
    return np.ascontiguousarray(idx * s, dtype=np.float64)


def test_solid_pairs_counts_every_pair_beyond_the_arrays():
    """A liquid particle at the centre of a 9^3 solid lattice with h = 3 s has as many
    solid neighbours within h as lattice sites within 3 s of it (counted directly: 102),
    more than the 64 slots per freezing particle the caller first allocates. The count
    must be the full one so that the caller can grow its arrays; it was capped silently."""
    s, h = 0.01, 0.03
    x = _lattice(9, s)
    n = x.shape[1]
    centre = n // 2
    ph = np.full(n, PHASE_RIGID, dtype=np.int8)
    ph[centre] = 0
    nl, order = points_list(x, h, x.min(axis=1) - h, x.max(axis=1) + h)
    xs = np.ascontiguousarray(x[:, order])
    d2 = ((x - x[:, [centre]]) ** 2).sum(axis=0)
    expected = int(np.count_nonzero((d2 < h * h) & (d2 > 0)))
    assert expected == 102
    new = np.array([np.flatnonzero(order == centre)[0]], dtype=np.int64)
    pid = order.astype(np.int64)
    cap = 64
    pi, pj = np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64)
    dx = np.empty((3, cap))
    k = phase.solid_pairs(xs, ph[order], pid, nl.off, nl.end, nl.nbr, h, new, pi, pj, dx)
    assert k == expected
    assert np.all(pi == centre) and len(set(pj.tolist())) == cap


def test_coincident_particles_get_no_bond_and_finite_gradients():
    """Two particles of one body at the same point: a bond of reference length 0 made
    the gradient 0/0 (NaN in every force of the body). Now they are not bonded to each
    other and every bond gradient is finite."""
    s, h = 0.01, 0.02
    x = np.concatenate([_lattice(3, s), _lattice(3, s)[:, [13]]], axis=1)  # centre twice
    key = np.zeros(x.shape[1], dtype=np.int64)
    table = bonds.bond_table(x, key, h)
    for a, b in ((13, 27), (27, 13)):
        row = table.nbr[table.offsets[a]:table.offsets[a + 1]]
        assert b not in row
    r = np.sqrt((table.x0 ** 2).sum(axis=0))
    assert r.min() > 0.5 * s
    vol = np.full(x.shape[1], s ** 3)
    elastic.reference_geometry(table, vol, h, np.ones(x.shape[1], dtype=bool))
    assert np.isfinite(table.d).all() and np.isfinite(table.vd).all()
