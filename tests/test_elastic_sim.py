"""Elastic bodies inside the full solver step (fluid pressure, walls, leap-frog): what
the elastic issue asks to be shown in motion.

Small coarse bodies (spacing 1 cm, 6^3 = 216 particles per cube) keep each run to a few
seconds. Sources of the expected values are given per test.
"""

import math

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

BASE = """\
name = "elastic_test"

[simulation]
duration = 1.0
fps = 10
particle_spacing = 0.01
gravity = {gravity}
{sim}
[container]
min = [0.0, 0.0, 0.0]
max = [{size}, {size}, {height}]
{container}
[materials.jelly]
rest_density = 1000.0
gas_constant = {k}
phase = "elastic"
youngs_modulus = {young}
poisson_ratio = 0.3
damping = {damping}
{mat}"""

CUBE = """
[[objects]]
name = "{name}"
shape = "box"
material = "jelly"
min = {lo}
max = {hi}
"""


def solver_for(tmp_path, young=1e5, gravity="[0.0, 0.0, 0.0]", size=0.3, height=0.3,
               cubes=(("cube", [0.12, 0.12, 0.12], [0.18, 0.18, 0.18]),), extra="", k=100.0,
               damping=0.0, sim="", container="", mat=""):
    """A solver over BASE with the cubes; ``sim``, ``container``, ``mat``: more keys
    (lines) of [simulation], [container] and the material."""
    text = BASE.format(gravity=gravity, size=size, height=height, young=young, k=k,
                       damping=damping, sim=sim, container=container, mat=mat) + "".join(
        CUBE.format(name=n, lo=list(lo), hi=list(hi)) for n, lo, hi in cubes) + extra
    path = tmp_path / f"scene_{abs(hash(text))}.toml"
    path.write_text(text, encoding="utf-8")
    model, st, bx = build(load_scene(path))
    return Solver(model, st, bx)


def residual_energy(sol):
    """U_z = sum_k c_k / 2 sum_j v_j w_kj |F_k x0_kj - (x_k - x_j)|^2 (J), the
    zero-energy-mode term's energy (sim/solids/implicit_elastic.py) at the fits of the last
    force evaluation; 0 without the term."""
    ze = sol.elastic.zero_energy
    if ze is None:
        return 0.0
    el, b, x = sol.elastic, sol.elastic.bonds, sol.state.x
    where = el.solids.where
    owner = np.repeat(np.arange(len(b.offsets) - 1), np.diff(b.offsets))
    on = b.active & (ze.coef[owner] > 0.0)
    k, j = owner[on], b.nbr[on]
    fk = ze.F[k].reshape(-1, 3, 3)
    e = np.einsum("bij,jb->ib", fk, b.x0[:, on]) - (x[:, where[k]] - x[:, where[j]])
    return float(0.5 * np.sum(ze.coef[k] * b.vol[j] * ze.wgt[on] * np.sum(e * e, axis=0)))


def total_energy(sol):
    """Kinetic and stored energy (J): the strain energy plus the zero-energy term's."""
    st = sol.state
    kinetic = 0.5 * np.sum(st.mass * np.sum(st.v**2, axis=0))
    strain = float(sol.elastic.energy @ sol.elastic.bonds.vol) + residual_energy(sol)
    return kinetic, strain


def run(sol, t_end, probe=None):
    out = []
    sol.prime()
    while sol.time < t_end:
        sol.step(sol.choose_dt())
        if probe:
            out.append((sol.time, *probe(sol)))
    return np.array(out)


def period_of(series):
    """Mean period (s) from the upward zero crossings of a signal minus its mean."""
    t, y = series[:, 0], series[:, 1] - series[:, 1].mean()
    up = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
    tc = t[up] - y[up] * (t[up + 1] - t[up]) / (y[up + 1] - y[up])
    assert len(tc) >= 3, "fewer than two full oscillations"
    return float(np.mean(np.diff(tc)))


def squeezed(sol, factor=0.97):
    st = sol.state
    c = st.x.mean(axis=1, keepdims=True)
    st.x[:] = c + (st.x - c) * factor
    return sol


def test_quadrupling_E_doubles_the_frequency(tmp_path):
    """A cube released from a uniform 3% compression in zero gravity oscillates (its
    breathing mode, seen in the RMS distance of the particles from the centroid); every
    elastic frequency scales as sqrt(E / rho), so 4 E must double it. Tolerance 15%
    (issue). (The extent max - min is no good here: single surface particles jitter at
    the step rate, and its "period" changed with dt.)"""
    periods = {}

    def rms(s):
        x = s.state.x
        return (np.sqrt(((x - x.mean(axis=1, keepdims=True)) ** 2).sum(axis=0).mean()),)

    for young in (5e4, 2e5):
        sol = squeezed(solver_for(tmp_path, young=young))
        series = run(sol, 0.06, probe=rms)
        periods[young] = period_of(series)
    ratio = periods[5e4] / periods[2e5]
    print(f"\nperiods {periods[5e4] * 1e3:.2f} ms (E = 5e4) and {periods[2e5] * 1e3:.2f} ms "
          f"(E = 2e5): ratio {ratio:.3f} (2 expected)")
    assert abs(ratio / 2.0 - 1.0) < 0.15


def test_a_spinning_body_keeps_its_energy_and_momentum(tmp_path):
    """A cube spinning at 20 rad/s in zero gravity with no contact: over 1,000 steps its
    energy (kinetic + strain) must not grow (leap-frog is symplectic and the corrected
    strain of a rotation is exactly zero; the zero-energy term's energy counted): measured
    -1.0e-5 to -4.1e-7, asserted within
    1e-4 (docs/physics.md's "1e-5"; it was 1%, issue 18); total momentum stays 0."""
    sol = solver_for(tmp_path)
    st = sol.state
    c = st.x.mean(axis=1, keepdims=True)
    w = np.array([[0.0], [0.0], [20.0]])
    st.v[:] = np.cross(w.T, (st.x - c).T).T
    sol.prime()
    e0 = sum(total_energy(sol))
    steps = 0
    worst, least = -np.inf, np.inf
    while steps < 1000:
        sol.step(sol.choose_dt())
        steps += 1
        rel = sum(total_energy(sol)) / e0 - 1.0
        worst, least = max(worst, rel), min(least, rel)
    p = np.abs((st.mass * st.v).sum(axis=1)).max() / (st.mass.sum() * 20.0 * 0.03)
    print(f"\n1000 steps ({sol.time * 1e3:.1f} ms): energy change from {least:+.2e} to "
          f"{worst:+.2e}, momentum {p:.1e} (relative)")
    assert worst < 1e-4 and least > -1e-4
    assert p < 1e-12


def test_two_cubes_dropped_on_each_other_stay_two_bodies(tmp_path):
    """Two elastic cubes of one material, one above the other, fall on the floor: no bond
    is made by contact, body_id keeps two values, and the closest particles of the two
    objects (and of the lower cube and the floor wall) never come closer than half a
    spacing (issue). Contact is the SPH pressure: k = 1000 (sound speed 32 m/s, twice the
    elastic wave speed) and a little damping (50 Pa s) make them settle. Measured: with
    k = 100 the cubes came within 0.39 S (0.41 S with damping) and the lower one sank
    into the floor wall; with k = 1000 and no damping 0.48 S, still bouncing after 0.4 s."""
    sol = solver_for(tmp_path, young=2e5, gravity="[0.0, 0.0, -9.81]", size=0.2, height=0.4,
                     k=1000.0, damping=50.0,
                     cubes=(("low", [0.07, 0.07, 0.02], [0.13, 0.13, 0.08]),
                            ("high", [0.075, 0.075, 0.12], [0.135, 0.135, 0.18])))
    st = sol.state
    n_bonds = sol.elastic.bonds.count
    s = 0.01
    closest = np.inf
    floor = np.inf

    def probe(sv):
        nonlocal closest, floor
        a = sv.state.x[:, sv.state.object_id == 0].T
        b = sv.state.x[:, sv.state.object_id == 1].T
        d = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)).min()
        closest = min(closest, d)
        floor = min(floor, a[:, 2].min())
        return (b[:, 2].min(),)

    series = run(sol, 0.4, probe=probe)
    low_top = st.x[2, st.object_id == 0].max()
    kinetic = 0.5 * np.sum(st.mass * np.sum(st.v**2, axis=0))
    print(f"\nclosest particles of the two cubes {closest / s:.2f} S; lowest particle "
          f"{floor / s:.2f} S above the floor; upper cube bottom at "
          f"{series[-1, 1] / s:.2f} S, lower cube top at {low_top / s:.2f} S; kinetic "
          f"energy at the end {kinetic:.1e} J")
    assert series[:, 1].min() < 0.1, "the upper cube must have come down onto the lower"
    assert closest > 0.5 * s
    assert floor > 0.0  # the wall's first layer is at -S/2: half a spacing away
    assert sol.elastic.bonds.count == n_bonds
    assert sorted(set(st.body_id.tolist())) == [0, 1]
    assert np.all(st.body_id[st.object_id == 0] == st.body_id[st.object_id == 0][0])


def test_cantilever_tip_deflection_scales_as_one_over_E(tmp_path):
    """A 16 x 4 x 4 cm bar clamped at one end sags under gravity. In small strain the tip
    deflection is w = q L^4 / (8 E I) (Euler-Bernoulli), so doubling E halves it: the
    time-averaged tip position over the undamped oscillation (its static deflection)
    must scale as 1/E within 15% (issue). The absolute value is printed against the
    beam formula."""
    results = {}
    for young in (1.6e6, 3.2e6):
        extra = 'clamp = [[0.0, 0.0, 0.0], [0.015, 0.3, 0.3]]\n'
        sol = solver_for(tmp_path, young=young, gravity="[0.0, 0.0, -9.81]", size=0.3,
                         height=0.3, cubes=(("bar", [0.0, 0.13, 0.13], [0.16, 0.17, 0.17]),),
                         extra=extra)
        st = sol.state
        tip = st.pid[st.x[0] > 0.15]  # by pid: the solver re-sorts the arrays every step
        z0 = st.x[2, np.isin(st.pid, tip)].mean()
        series = run(sol, 0.4, probe=lambda s: (
            z0 - s.state.x[2, np.isin(s.state.pid, tip)].mean(),))
        # the mean over whole periods of the undamped swing: between the first and last
        # upward crossings of the swing's own mean
        t, w = series[:, 0], series[:, 1]
        y = w - w.mean()
        up = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
        assert len(up) >= 3
        sl = slice(up[0], up[-1])
        results[young] = float(np.trapezoid(w[sl], t[sl]) / (t[sl][-1] - t[sl][0]))
    L, b = 0.15, 0.04
    q = 1000.0 * 9.81 * b * b
    beam = {e: q * L**4 / (8 * e * b**4 / 12) for e in results}
    ratio = results[1.6e6] / results[3.2e6]
    print("\n" + ", ".join(f"E = {e:g}: tip {results[e] * 1e3:.3f} mm (beam {beam[e] * 1e3:.3f})"
                          for e in results) + f"; ratio {ratio:.3f} (2 expected)")
    assert abs(ratio / 2.0 - 1.0) < 0.15


def mean_over_periods(series):
    """Time average of series[:, 1] between its first and last upward crossings of its
    own mean: the rest position of an undamped swing. A bar that creeps without swinging
    (plastic flow dissipates the swing) rests where it ended."""
    t, w = series[:, 0], series[:, 1]
    y = w - w.mean()
    up = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
    if len(up) < 3:
        return float(w[-1])
    sl = slice(up[0], up[-1])
    return float(np.trapezoid(w[sl], t[sl]) / (t[sl][-1] - t[sl][0]))


IMPLICIT = 'solver = "dfsph"\nelasticity = "implicit"\n'


@pytest.mark.parametrize("path", ["explicit", "implicit"])
@pytest.mark.parametrize("limit", [np.inf, 0.002])
def test_a_bar_loaded_and_unloaded_returns_or_stays_bent(tmp_path, limit, path):
    """A clamped bar sags under gravity (the load); then gravity is switched off (the
    unload) and the bar swings about its new rest shape, whose position is the swing's
    mean over whole periods. Below the elastic limit it returns to its shape: the residual
    (plastic) strain is 0 (under 1%: issue) and the rest position is within a tenth of
    the sag of the start. With an elastic limit of 0.2% (the sag strains the bar to about
    1%) a permanent bend remains, and no plastic strain exceeds the 5% plastic limit.
    On both elastic paths (issue 13: implicit elasticity, whose zero-energy term yields
    with the material: measured 79% of the sag kept, 30% before it did)."""
    extra = 'clamp = [[0.0, 0.0, 0.0], [0.015, 0.3, 0.3]]\n'
    sol = solver_for(tmp_path, young=1.6e6, gravity="[0.0, 0.0, -9.81]",
                     cubes=(("bar", [0.0, 0.13, 0.13], [0.16, 0.17, 0.17]),), extra=extra,
                     sim=IMPLICIT if path == "implicit" else "")
    el = sol.elastic
    el.yield_strain[el.pids] = limit
    el.plastic_limit[el.pids] = 0.05
    st = sol.state
    tip = st.pid[st.x[0] > 0.15]
    z0 = st.x[2, np.isin(st.pid, tip)].mean()

    def sag(s):
        return (z0 - s.state.x[2, np.isin(s.state.pid, tip)].mean(),)

    loaded = mean_over_periods(run(sol, 0.3, probe=sag))
    sol.model.gravity[:] = 0.0
    t_unload = sol.time
    after = []
    while sol.time < t_unload + 0.3:
        sol.step(sol.choose_dt())
        after.append((sol.time, *sag(sol)))
    rest = mean_over_periods(np.array(after))
    plastic = np.sqrt((el.eps_p[:3] ** 2).sum(axis=0) + 2 * (el.eps_p[3:] ** 2).sum(axis=0))
    print(f"\n{path}, elastic limit {limit}: mean sag under load {loaded * 1e3:.2f} mm, "
          f"rest position "
          f"after unloading {rest * 1e3:.2f} mm, plastic strain up to {plastic.max():.4f}")
    assert loaded > 2e-3, "the load must bend the bar"
    if limit == np.inf:
        assert plastic.max() < 0.01
        assert abs(rest) < 0.1 * loaded
    else:
        assert rest > 0.3 * loaded, "a permanent bend must remain"
        assert plastic.max() <= 0.05 + 1e-12


def test_skipping_the_inside_of_bodies_changes_no_force(tmp_path):
    """fluid.contacts lets the pair pass skip body particles that only see their own body
    (all their pairs are masked). Safety: every particle with a particle of another body,
    or fluid, within h is kept (checked by brute force), and the accelerations are the
    same to the last bit as with no particle skipped. Use: most of an 8^3 cube's inside
    is skipped."""
    text = BASE.format(gravity="[0.0, 0.0, -9.81]", size=0.3, height=0.3, young=1e5, k=100.0,
                       damping=0.0, sim="", container="", mat="") + """
[materials.water]
rest_density = 1000.0
gas_constant = 100.0

[[objects]]
name = "pool"
shape = "box"
material = "water"
min = [0.0, 0.0, 0.0]
max = [0.3, 0.3, 0.06]
""" + "".join(CUBE.format(name=n, lo=lo, hi=hi) for n, lo, hi in (
        ("a", [0.05, 0.05, 0.06], [0.13, 0.13, 0.14]),
        ("b", [0.13, 0.05, 0.06], [0.21, 0.13, 0.14])))
    path = tmp_path / "contacts.toml"
    path.write_text(text, encoding="utf-8")
    # the cell-walk force pass of WCSPH skips rows (DFSPH walks its neighbour list)
    model, st, bx = build(load_scene(path, overrides=['simulation.solver="wcsph"']))
    sol = Solver(model, st, bx)
    sol.prime()
    kept = st.contact.copy()
    acc = st.a.copy()
    d = np.sqrt(((st.x.T[:, None, :] - st.x.T[None, :, :]) ** 2).sum(-1))
    foreign = (st.body_id[None, :] != st.body_id[:, None]) | (st.body_id[:, None] < 0)
    needs = ((d < model.h) & foreign).any(axis=1) | (st.body_id < 0)
    assert np.all(kept[needs])
    inside = (st.body_id >= 0) & ~kept
    print(f"\nskipped {inside.sum()} of {np.sum(st.body_id >= 0)} body particles")
    assert inside.sum() > 0.2 * np.sum(st.body_id >= 0)
    st.contact[:] = True
    st.a[:] = 0.0
    from sphpipe.sim.fluid import equation_of_state as fluid
    m, w = model, sol.walls
    fluid.forces(st.x, st.v, st.cells, st.mass, st.vol, st.pd, st.mu, st.body_id, st.shield,
                 st.contact,
                 sol.sorter.cell_start, w.x, w.cell_start, w.vol, w.pd, w.near, sol.grid.dims,
                 m.h, m.v0, m.wall_friction, m.gravity, st.a)
    sol.elastic.add_forces(st, 0.0)
    assert np.array_equal(st.a, acc)
