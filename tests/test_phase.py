"""Phase change (sim/thermal/phase.py, Solenthaler 2007 §Phase Changes): melting and
solidification from temperature, bonds made and removed in one place, bodies merging,
and momentum through rigid merges and splits.

Coarse scenes (spacing 1 cm, a few hundred particles); run with -s for the numbers.
"""

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

S = 0.01

BASE = """\
name = "phase_test"

[simulation]
duration = 1.0
particle_spacing = 0.01
gravity = {gravity}

[container]
min = [0.0, 0.0, 0.0]
max = [{size}, {size}, 0.15]
open_top = false

[materials.wax]
rest_density = 1000.0
gas_constant = 200.0
viscosity = 5.0
phase = "{kind}"
youngs_modulus = 1e5
damping = {damping}
melting_point = {t_melt}
solidification_point = {t_solid}
diffusivity = {c}
"""


def scene(tmp_path, objects, sources="", gravity="[0.0, 0.0, -9.81]", size=0.12, kind="rigid",
          t_melt=310.0, t_solid=310.0, c=2e-3, damping=0.0):
    text = BASE.format(gravity=gravity, size=size, kind=kind, t_melt=t_melt, t_solid=t_solid,
                       c=c, damping=damping) + "".join(objects) + sources
    path = tmp_path / f"phase_{abs(hash(text))}.toml"
    path.write_text(text, encoding="utf-8")
    model, st, bx = build(load_scene(path))
    sol = Solver(model, st, bx)
    sol.prime()
    return sol


def box(name, lo, hi, temperature=290.0, extra=""):
    return (f'\n[[objects]]\nname = "{name}"\nshape = "box"\nmaterial = "wax"\n'
            f"min = {lo}\nmax = {hi}\ntemperature = {temperature}\n{extra}")


def source(name, lo, hi, temperature, schedule=None):
    sched = "" if schedule is None else f"schedule = {schedule}\n"
    return (f'\n[[heat_sources]]\nname = "{name}"\nmin = {lo}\nmax = {hi}\n'
            f"temperature = {temperature}\n{sched}")


HOT_FLOOR = source("floor", [-1.0, -1.0, -1.0], [1.0, 1.0, 0.0], 400.0)


def melt_history(sol, t_end, every=0.05):
    """(times, melted fraction) and each particle's (by pid) first melting time."""
    st = sol.state
    first = np.full(st.n, np.inf)
    times, frac = [], []
    next_t = every
    while sol.time < t_end:
        sol.step(sol.choose_dt())
        liquid = st.pid[st.phase == 0]
        first[liquid] = np.minimum(first[liquid], sol.time)
        if sol.time >= next_t:
            times.append(sol.time)
            frac.append(np.mean(st.phase == 0))
            next_t += every
    return np.array(times), np.array(frac), first


def test_a_block_on_a_hot_plate_melts_from_the_bottom_up(tmp_path):
    """A rigid 6 S cube of wax (t_melt = t_solid = 310 K) at 290 K on a floor held at 400 K
    (issue): the melted fraction rises monotonically, the lowest layers go first (the
    first melting time rises with the initial height, layer by layer), a higher t_melt
    melts it later, and so does a lower diffusion constant."""
    cube = [box("cube", [0.03, 0.03, 0.0], [0.09, 0.09, 0.06])]
    c0 = 5e-4

    def run(**kw):
        kw.setdefault("c", c0)
        sol = scene(tmp_path, cube, HOT_FLOOR, **kw)
        z0 = sol.state.in_output_order("x")[:, 2].copy()
        t, f, first = melt_history(sol, 1.0)
        return z0, t, f, first

    z0, t, f, first = run()
    layers = [np.median(first[np.abs(z0 - (k + 0.5) * S) < 1e-6]) for k in range(6)]
    half = t[np.argmax(f >= 0.3)] if f.max() >= 0.3 else np.inf
    _, t2, f2, _ = run(t_melt=330.0, t_solid=330.0)
    later_melt = t2[np.argmax(f2 >= 0.3)] if f2.max() >= 0.3 else np.inf
    _, t3, f3, _ = run(c=0.5 * c0)
    later_c = t3[np.argmax(f3 >= 0.3)] if f3.max() >= 0.3 else np.inf
    print(f"\nmelted fraction every 0.05 s: {np.round(f, 2)}\nmedian first-melt time per "
          f"layer: {np.round(layers, 3)} s\n30% melted at {half:.2f} s; with t_melt 330 K "
          f"at {later_melt:.2f} s; with half the diffusivity at {later_c:.2f} s")
    assert f[-1] > 0.3
    assert np.all(np.diff(f) >= 0)
    finite = [v for v in layers if np.isfinite(v)]
    assert len(finite) >= 2 and np.all(np.diff(finite) > 0)
    assert later_melt > half
    assert later_c > half


def two_blocks(tmp_path, heat, kind="elastic"):
    """Two wax blocks side by side, touching (adjacent lattice columns), objects a and b."""
    objs = [box("a", [0.01, 0.03, 0.0], [0.05, 0.07, 0.04]),
            box("b", [0.05, 0.03, 0.0], [0.09, 0.07, 0.04])]
    src = ""
    if heat:
        # heat under a only, then cool the whole floor (Fig. 1 top)
        src = (source("under_a", [-1.0, -1.0, -1.0], [0.05, 1.0, 0.0], 400.0, [[0.0, 0.5]])
               + source("cold", [-1.0, -1.0, -1.0], [1.0, 1.0, 0.0], 250.0, [[0.5, 100.0]]))
    return scene(tmp_path, objs, src, kind=kind, t_melt=310.0, t_solid=305.0, size=0.1)


def bodies_of(st):
    return sorted(set(st.body_id[st.body_id >= 0].tolist()))


@pytest.mark.parametrize("heat", [False, True], ids=["untouched", "heated_then_cooled"])
def test_touching_blocks_merge_only_through_melt_and_refreeze(tmp_path, heat):
    """Fig. 1 top (issue): two touching elastic blocks stay two bodies when nothing melts
    (bonds are never made by contact); when the one is heated until it partly melts and
    the floor is then cooled, the refrozen matter bonds to both and they are one body,
    which comes to rest (all speeds under 5 cm/s at 1.5 s; without the pressure inside
    bodies that phase-change materials keep, the refrozen body shook at 1-4 m/s)."""
    sol = two_blocks(tmp_path, heat)
    st = sol.state
    assert len(bodies_of(st)) == 2
    most_melted = 0.0
    while sol.time < 1.5:
        sol.step(sol.choose_dt())
        most_melted = max(most_melted, float(np.mean(st.phase == 0)))
    n = len(bodies_of(st))
    print(f"\nheat={heat}: most melted {most_melted * 100:.0f}%; at the end "
          f"{np.mean(st.phase == 0) * 100:.0f}% liquid, {n} bodies, fastest particle "
          f"{np.abs(st.v).max() * 100:.2f} cm/s; bonds left out {sol.phase_change.left_out}")
    if heat:
        assert most_melted > 0.05
        assert np.mean(st.phase == 0) == 0.0
        assert n == 1
        assert np.abs(st.v).max() < 0.05
    else:
        assert most_melted == 0.0 and n == 2


def test_rigid_merge_and_split_conserve_momentum(tmp_path):
    """Two rigid wax blocks, moving and one spinning, with a layer of liquid wax between
    them, in zero gravity. The layer freezes: it bonds to both blocks and the three become
    one rigid body, whose particles then all move rigidly; the layer melts again: two
    bodies and a liquid. Total linear and angular momentum of all particles (after the
    rebuilt bodies have set their particles' velocities) are conserved through both to
    round-off: 4.2e-15 relative measured, 1e-12 asserted (it was 1e-6, issue 18)."""
    objs = [box("a", [0.02, 0.04, 0.04], [0.05, 0.07, 0.07], extra="velocity = [0.3, 0.0, 0.1]\n"
                "angular_velocity = [0.0, 0.0, 4.0]\n"),
            box("bridge", [0.05, 0.04, 0.04], [0.06, 0.07, 0.07], temperature=350.0,
                extra="velocity = [0.1, 0.0, 0.0]\n"),
            box("b", [0.06, 0.04, 0.04], [0.09, 0.07, 0.07], extra="velocity = [-0.2, 0.1, 0.0]\n")]
    # c > 0 only because a melting material must conduct; heat never runs here (the
    # temperatures are set by hand)
    sol = scene(tmp_path, objs, gravity="[0.0, 0.0, 0.0]", c=1e-9)
    st, rb = sol.state, sol.rigid

    def momenta():
        x, v, m = st.x, st.v, st.mass
        p = (m * v).sum(axis=1)
        com = (m * x).sum(axis=1) / m.sum()
        ang = np.cross((x - com[:, None]).T, (m * v).T).sum(axis=0)
        return p, ang

    assert rb.count == 2
    p0, l0 = momenta()
    # merge: the bridge freezes (set cold), bonding to both blocks -> one rigid body
    st.temperature[st.object_id == 1] = 290.0
    assert sol.change_phase()
    assert rb.count == 1 and len(bodies_of(st)) == 1
    p1, l1 = momenta()
    # split: the bridge melts again -> two rigid bodies, the bridge liquid
    st.temperature[st.object_id == 1] = 350.0
    assert sol.change_phase()
    assert rb.count == 2 and len(bodies_of(st)) == 2
    p2, l2 = momenta()
    scale_p = np.linalg.norm(p0)
    scale_l = np.linalg.norm(l0)
    err = max(np.abs(p1 - p0).max() / scale_p, np.abs(p2 - p0).max() / scale_p,
              np.abs(l1 - l0).max() / scale_l, np.abs(l2 - l0).max() / scale_l)
    print(f"\nmomentum through merge and split: {err:.1e} relative")
    assert err < 1e-12


def test_local_geometry_updates_equal_a_full_recomputation(tmp_path):
    """Phase change recomputes volumes, corrected gradients and force factors only around
    the particles whose bonds it edited (elastic.reference_geometry). Through the melt
    and refreeze of Fig. 1 top, after every edit the tables equal a full recomputation
    bit for bit (on active bonds: free slots hold no bond), and the union-find bodies
    equal scipy's connected components."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from sphpipe.sim.solids import elastic

    sol = two_blocks(tmp_path, heat=True)
    E = sol.elastic
    events = 0
    edits = sol.phase_change.melted + sol.phase_change.frozen
    while sol.time < 1.0:
        sol.step(sol.choose_dt())
        now = sol.phase_change.melted + sol.phase_change.frozen
        if now == edits:
            continue
        edits = now
        events += 1
        b = E.bonds
        keep = {k: getattr(b, k).copy() for k in ("vol", "d", "vd", "vd_rev")}
        kmat = E.kmat.copy()
        full = elastic.reference_geometry(b, E.rest_volume, E.h, E.correct)
        act = b.active
        assert np.array_equal(keep["vol"], b.vol)
        for k in ("d", "vd", "vd_rev"):
            assert np.array_equal(keep[k][:, act], getattr(b, k)[:, act]), k
        assert np.array_equal(kmat, full)
        # bodies: numbered by their smallest pid, as scipy's components renumbered
        n = len(b.offsets) - 1
        rows = np.repeat(np.arange(n), np.diff(b.offsets))
        m = act & sol.bodies.is_solid[rows] & sol.bodies.is_solid[b.nbr]
        _, lab = connected_components(coo_matrix((np.ones(m.sum()), (rows[m], b.nbr[m])),
                                                 shape=(n, n)), directed=False)
        solid = np.flatnonzero(sol.bodies.is_solid)
        _, first = np.unique(lab[solid], return_index=True)
        want = np.full(n, -1)
        order = np.argsort(first)
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        want[solid] = rank[np.searchsorted(np.unique(lab[solid]), lab[solid])]
        assert np.array_equal(sol.state.in_output_order("body_id"), want)
    print(f"\n{events} phase-change edits, each equal to a full recomputation")
    assert events >= 10
