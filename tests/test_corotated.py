"""Corotated elasticity (sim/solids/corotated.py, Kugelstadt et al. 2021) with the stretch
system's factor (sim/solids/stretch_system.py): the rotation extraction against the polar
decomposition, the assembled matrix against the matrix-free operator it preconditions,
bending against Euler-Bernoulli at two resolutions (and what the zero-energy control
does for it), the hanging bar's stretch, a stiff block at rest at the flow step, and the
momenta of a spinning body. Sources and tolerances are given per test.
"""

import numpy as np
import pytest

from sphpipe.sim.solids.corotated_stress import (corotated_increment, corotated_stress,
                                                rotation_sensitivity, rotations)
from sphpipe.sim.solids.stretch_system import assemble

from test_elastic_sim import run, solver_for

COROTATED = 'solver = "dfsph"\nelasticity = "corotated"\n'


def corotated_solver(tmp_path, **kw):
    return solver_for(tmp_path, sim=COROTATED + kw.pop("sim", ""), **kw)


def polar_rotation(f):
    u, _, vt = np.linalg.svd(f)
    r = u @ vt
    if np.linalg.det(r) < 0:  # the rotation closest to an inverted F (Mueller 2016)
        u[:, -1] *= -1
        r = u @ vt
    return r


def test_rotation_extraction_finds_the_polar_rotation():
    """The extraction (Newton on the rotation, Kugelstadt et al. 2018) maximises
    tr(R^T F); for det F > 0 that is the R of the polar decomposition F = R S (numpy's SVD
    here). From the identity, 30 iterations on strained and turned F (stretches 0.7 to
    1.5, any rotation) must give it to 1e-10; warm-started from the rotation of F turned
    by 0.05 rad (a body spinning at 50 rad/s for a 1 ms step), the two iterations a step
    uses must give it to 1e-12 (Newton's quadratic convergence: 1e-14 measured)."""
    rng = np.random.default_rng(3)
    n = 200
    F = np.zeros((n, 9))
    truth = np.zeros((n, 3, 3))
    for k in range(n):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        q *= np.sign(np.linalg.det(q))
        s = rng.uniform(0.7, 1.5, 3)
        v, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        f = q @ v @ np.diag(s) @ v.T  # R S, S symmetric positive definite
        F[k] = f.ravel()
        truth[k] = polar_rotation(f)
    pids = np.arange(n, dtype=np.int64)
    quat = np.zeros((n, 4))
    quat[:, 0] = 1.0
    R = np.zeros((n, 9))
    rotations(pids, F, quat, 30, R)
    err = np.abs(R.reshape(n, 3, 3) - truth).max()
    # turn every F by 0.05 rad about a random axis, warm start from the quaternions found
    turned = np.zeros_like(F)
    truth2 = np.zeros_like(truth)
    for k in range(n):
        ax = rng.normal(size=3)
        ax *= 0.05 / np.linalg.norm(ax)
        kx = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
        th = np.linalg.norm(ax)  # Rodrigues' formula
        rot = np.eye(3) + np.sin(th) / th * kx + (1 - np.cos(th)) / th**2 * (kx @ kx)
        f = rot @ F[k].reshape(3, 3)
        turned[k] = f.ravel()
        truth2[k] = polar_rotation(f)
    rotations(pids, turned, quat, 2, R)
    err2 = np.abs(R.reshape(n, 3, 3) - truth2).max()
    print(f"\nfrom identity: {err:.1e}; warm-started, 2 iterations: {err2:.1e}")
    assert err < 1e-10
    assert err2 < 1e-12


def random_deformations(rng, n, lo, hi):
    """n deformation gradients R V diag(s) V^T (N, 9), stretches s in [lo, hi]."""
    F = np.zeros((n, 9))
    for k in range(n):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        q *= np.sign(np.linalg.det(q))
        v, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        F[k] = (q @ v @ np.diag(rng.uniform(lo, hi, 3)) @ v.T).ravel()
    return F


def polar_rotations(F):
    """R (N, 9) of each F (N, 9) by the extraction, from the identity."""
    n = len(F)
    quat = np.zeros((n, 4))
    quat[:, 0] = 1.0
    R = np.zeros((n, 9))
    rotations(np.arange(n, dtype=np.int64), F, quat, 30, R)
    return R


def stress_increment(F, dF, shear, lam):
    """corotated_increment of dF at F (a = 1)."""
    n = len(F)
    pids = np.arange(n, dtype=np.int64)
    R = polar_rotations(F)
    B, dP = np.zeros((n, 9)), np.zeros((n, 9))
    rotation_sensitivity(pids, F, R, B)
    corotated_increment(pids, dF, R, B, np.full(n, shear), np.full(n, lam), 1.0, dP)
    return dP


def stress(F, shear, lam):
    """The corotated stress P(F)."""
    n = len(F)
    P = np.zeros((n, 9))
    corotated_stress(np.arange(n, dtype=np.int64), F, polar_rotations(F), np.full(n, shear),
                     np.full(n, lam), P)
    return P


def test_the_stress_increment_is_the_derivative_of_the_corotated_stress():
    """The solve's stress increment (corotated_increment with R's own turn,
    rotation_sensitivity) against the central difference of the corotated stress P(F) =
    2 G (F - R(F)) (lam = 0: the volume term's lam (tr S - 3) dR is left out by design)
    at stretched F (stretches 1.0 to 1.4, every pair's sum above 2: nothing is clamped),
    step 1e-6: equal to 1e-6 relative (the difference's truncation, measured 1e-9). At
    compressed F (stretches 0.6 to 1.0) the clamped increment keeps the energy's
    curvature dF : dP >= 0 for every dF (positive semi-definite, as conjugate gradients
    need), where the exact one has negative curvature (checked: it does)."""
    rng = np.random.default_rng(5)
    n, G, eps = 100, 1.0, 1e-6
    F = random_deformations(rng, n, 1.0, 1.4)
    dF = rng.normal(size=(n, 9))
    fd = (stress(F + eps * dF, G, 0.0) - stress(F - eps * dF, G, 0.0)) / (2 * eps)
    inc = stress_increment(F, dF, G, 0.0)
    err = np.abs(inc - fd).max() / np.abs(fd).max()
    Fc = random_deformations(rng, n, 0.6, 1.0)
    curv, exact = [], []
    for _ in range(20):
        d = rng.normal(size=(n, 9))
        curv.append(np.sum(d * stress_increment(Fc, d, G, 0.0), axis=1).min())
        e = (stress(Fc + eps * d, G, 0.0) - stress(Fc - eps * d, G, 0.0)) / (2 * eps)
        exact.append(np.sum(d * e, axis=1).min())
    print(f"\nstretched: relative difference {err:.1e}; compressed: least curvature "
          f"{min(curv):.2e} clamped, {min(exact):.2e} exact")
    assert err < 1e-6
    assert min(curv) > -1e-12
    assert min(exact) < -1e-3, "the compressed F's exact curvature is negative somewhere"


def test_the_assembled_stretch_matrix_is_the_operator_it_preconditions(tmp_path):
    """The stretch system's matrix (stretch_system.assemble: M + dt^2 K_s, K_s the Hessian
    of G |F - R|^2 and of the zero-energy term) applied to a random velocity field must
    equal the solve's matrix-free operator with lam = 0 (corotated.force_increment: the
    same energy's increments, with R's own turn left out) on the free rows, to round-off (1e-10 relative): the
    factor then is the exact inverse of the stretch part of the system."""
    sol = corotated_solver(tmp_path, young=1e6, damping=0.0,
                           cubes=(("bar", [0.0, 0.13, 0.13], [0.08, 0.17, 0.17]),),
                           extra='clamp = [[0.0, 0.0, 0.0], [0.015, 0.3, 0.3]]\n')
    run(sol, 0.002)
    cor, el = sol.scheme.elastic_solve, sol.elastic
    dt = 1e-3
    free = np.flatnonzero(cor.free)
    assert 0 < len(free) < len(el.pids), "the clamp holds some of the bar"
    A = assemble(el.pids, free, el.bonds, el.shear, cor.coef, cor.wgt, el.mass, dt)
    rng = np.random.default_rng(0)
    w = np.zeros((3, sol.state.n))
    w[:, free] = rng.normal(size=(3, len(free)))
    lam = el.lam.copy()
    el.lam[:] = 0.0
    cor.modulus[:] = el.shear
    cor.B[:] = 0.0  # R held, as in the factor's matrix
    cor.contact = None
    kw = np.zeros_like(w)
    cor.force_increment(w, dt, kw)
    el.lam[:] = lam
    matrix_free = el.mass[free] * w[:, free] - kw[:, free]
    assembled = (A @ w[:, free].T).T
    err = np.abs(assembled - matrix_free).max() / np.abs(matrix_free).max()
    print(f"\n{len(free)} free rows, {A.nnz} entries: relative difference {err:.1e}")
    assert err < 1e-10


CANTILEVER = """\
name = "cantilever"
[simulation]
duration = 2.0
particle_spacing = {s}
gravity = [0.0, 0.0, -9.81]
solver = "dfsph"
elasticity = "corotated"
[container]
min = [0.0, 0.0, 0.0]
max = [{cx}, {cy}, {cz}]
[materials.m]
rest_density = 1000.0
gas_constant = 1000.0
phase = "elastic"
youngs_modulus = 2e7
poisson_ratio = 0.3
damping = {damping}
zero_energy_control = {gamma}
[[objects]]
name = "bar"
shape = "box"
material = "m"
min = [0.0, {y0}, {z0}]
max = [{x1}, {y1}, {z1}]
clamp = [[0.0, 0.0, 0.0], [{xc}, {cy}, {cz}]]
"""


def cantilever_series(tmp_path, spacing, gamma, t_end=1.0, damping=3000.0):
    """Tip deflection (m) against time (t, sag rows) of a flat cantilever four particles thick: 8 x 4 spacings in
    section, 36 spacings free (from the clamp's last layer to the tip layer), three
    layers clamped, E = 2e7 Pa, rho = 1000, sagging under its own weight with
    Kelvin-Voigt damping ``damping`` (Pa s; 3000 barely touches the bending: Kelvin-Voigt's damping
    ratio is eta omega / (2 E), 0.3% here), released straight at t = 0; and the solver."""
    from sphpipe.scene import load_scene
    from sphpipe.sim.model import build
    from sphpipe.sim.solver import Solver

    s = spacing
    geometry = dict(s=s, gamma=gamma, damping=damping, cx=45 * s, cy=12 * s, cz=50 * s, y0=2 * s,
                    y1=10 * s, z0=30 * s, z1=34 * s, x1=39 * s, xc=3 * s)
    path = tmp_path / f"cantilever_{spacing}_{gamma}_{damping}.toml"
    path.write_text(CANTILEVER.format(**geometry), encoding="utf-8")
    sol = Solver(*build(load_scene(path)))
    st = sol.state
    tip = st.pid[st.x[0] > 38 * s]
    z0 = st.x[2, np.isin(st.pid, tip)].mean()
    sags = run(sol, t_end, lambda q: (z0 - q.state.x[2, np.isin(q.state.pid, tip)].mean(),))
    return sags, sol


def cantilever_sag(tmp_path, spacing, gamma, t_end=1.0):
    """The tip's mean deflection (m) over the whole periods after 0.2 s, and the solver."""
    sags, sol = cantilever_series(tmp_path, spacing, gamma, t_end)
    return whole_periods_mean(sags[sags[:, 0] > 0.2]), sol


def whole_periods_mean(series):
    """Mean of a swinging signal (t, y) over its whole periods: from its first to its last
    upward crossing of its mean (a partial period would bias it by up to its amplitude
    over the number of periods)."""
    y = series[:, 1]
    d = y - y.mean()
    up = np.flatnonzero((d[:-1] < 0) & (d[1:] >= 0))
    assert len(up) >= 3, "fewer than two whole periods"
    return float(y[up[0]:up[-1]].mean())


def euler_bernoulli(spacing, young=2e7, rho=1000.0):
    """rho g A L^4 / (8 E I), I = b t^3 / 12, of the cantilever above."""
    length, width, thickness = 36 * spacing, 8 * spacing, 4 * spacing
    return rho * 9.81 * width * thickness * length**4 / (8 * young * width * thickness**3 / 12)


@pytest.mark.parametrize("spacing", [0.01, 0.005])
def test_a_flat_cantilever_bends_as_euler_bernoulli_says(tmp_path, spacing):
    """Issue 30: a clamped cantilever four particles thick, of a width and length no
    other test uses (8 x 4 cm, 0.36 m free at 1 cm spacing; the same shape at half the
    size at 0.5 cm), within 15% of Euler-Bernoulli on the corotated path at both
    resolutions (L / t = 9: shear adds under 2%, Timoshenko); measured in the print."""
    sag, sol = cantilever_sag(tmp_path, spacing, 1.0)
    beam = euler_bernoulli(spacing)
    print(f"\nspacing {spacing}: tip {sag * 1e3:.3f} mm, Euler-Bernoulli {beam * 1e3:.3f} mm,"
          f" ratio {sag / beam:.3f}; steps {sol.steps}")
    assert abs(sag / beam - 1.0) < 0.15


def test_without_the_zero_energy_control_the_cantilever_is_too_soft(tmp_path):
    """The same cantilever (four particles thick) without the zero-energy-mode term: the
    SPH strain does not see the bending modes' non-affine part, and the bar sags more
    than 25% past Euler-Bernoulli (measured +67%): the control is what makes the test
    above pass."""
    sag, _ = cantilever_sag(tmp_path, 0.01, 0.0)
    ratio = sag / euler_bernoulli(0.01)
    print(f"\nwithout the control: ratio {ratio:.3f}")
    assert ratio > 1.25


def euler_bernoulli_period(spacing, young=2e7, rho=1000.0):
    """The cantilever's first bending period (s): 2 pi L^2 / (1.875^2 sqrt(E I / (rho A)))."""
    length, thickness = 36 * spacing, 4 * spacing
    return 2 * np.pi * length**2 / (1.8751**2 * np.sqrt(young * thickness**2 / (12 * rho)))


def test_the_cantilever_swings_at_its_euler_bernoulli_frequency(tmp_path, monkeypatch):
    """Dynamics, not only the rest shape: the same cantilever at 1 cm swings with the
    period of Euler-Bernoulli's first mode within 10% (Timoshenko's shear and rotary
    inertia lengthen it by under 1% at L / t = 9; measured in the print). It does so
    because the solve's operator includes R's own turn (corotated_increment): with R held
    in the whole solve (the factor's matrix, the paper's splitting) the local turns of the
    bending are resisted by the stretch stiffness dt^2 G / (rho h^2) (50 times the mass
    here) and the period is more than 25% too long (measured 1.5 times, undamped)."""
    from sphpipe.sim.solids import corotated
    from test_elastic_sim import period_of

    beam = euler_bernoulli_period(0.01)
    series, _ = cantilever_series(tmp_path, 0.01, 1.0, 0.6)
    period = period_of(series[series[:, 0] > 0.05])
    monkeypatch.setattr(corotated, "rotation_sensitivity", lambda pids, F, R, B: None)
    # undamped: with R held the damping would resist the turns too, and the bar creeps
    held, _ = cantilever_series(tmp_path, 0.01, 1.0, 0.6, damping=0.0)
    period_held = period_of(held[held[:, 0] > 0.05])
    print(f"\nperiod {period:.4f} s, Euler-Bernoulli {beam:.4f} s, ratio {period / beam:.3f};"
          f" R held: {period_held / beam:.3f}")
    assert abs(period / beam - 1.0) < 0.10
    assert period_held / beam > 1.25



MIXED = """
[materials.steel]
rest_density = 1000.0
gas_constant = 100.0
phase = "rigid"

[[objects]]
name = "core"
shape = "box"
material = "steel"
min = [0.14, 0.14, 0.14]
max = [0.16, 0.16, 0.16]
velocity = [0.2, 0.0, 0.0]
angular_velocity = [0.0, 0.0, 5.0]

[[objects]]
name = "shell"
shape = "box"
material = "jelly"
min = [0.11, 0.11, 0.11]
max = [0.19, 0.19, 0.19]
velocity = [0.2, 0.0, 0.0]
angular_velocity = [0.0, 0.0, 5.0]
bonded_to = ["core"]
"""


def momenta(st):
    m, x, v = st.mass, st.x, st.v
    c = (m * x).sum(axis=1) / m.sum()
    return (m * v).sum(axis=1), np.cross((x - c[:, None]).T, (m * v).T).sum(axis=0), c


def test_a_light_rigid_core_moves_with_its_stiff_shell(tmp_path):
    """A rigid core of 8 particles (2^3) bonded inside an elastic cube of E = 1e7 Pa (8^3,
    1 cm, zero gravity), the whole spinning at 5 rad/s and moving at 0.2 m/s, for
    0.3 s at the corotated path's 1 ms steps. The core is in the solve as its velocity
    and turn rate (corotated.rigid_frames); as a Dirichlet row that only takes the
    reaction (the implicit path's way) the bonds' stiffness over the core's small mass,
    dt^2 k / m of about 300 here, makes that coupling explicit, and unstable. Asserted:
    the kinetic energy never rises past 1.001 of the start (backward Euler only takes
    energy out), momentum kept to 1e-10 of M v (round-off of the internal forces, which
    are 1e3 times the momentum's change per step here) and angular momentum to 1e-6
    (measured in the print), and the core turns with the shell: its particles' speed about the
    centre of mass within 10% of r omega."""
    sol = corotated_solver(tmp_path, young=1e7, damping=0.0, cubes=(), extra=MIXED)
    st = sol.state
    core = st.phase == 2
    assert core.sum() == 8, "the core is 2^3 rigid particles"
    sol.prime()
    p0, l0, _ = momenta(st)
    k0 = 0.5 * float(np.sum(st.mass * (st.v ** 2).sum(axis=0)))
    most = 0.0
    while sol.time < 0.3:
        sol.step(sol.choose_dt())
        most = max(most, 0.5 * float(np.sum(st.mass * (st.v ** 2).sum(axis=0))) / k0)
    p1, l1, c = momenta(st)
    core = st.phase == 2
    r = st.x[:, core] - c[:, None]
    rel = st.v[:, core] - (st.mass * st.v).sum(axis=1)[:, None] / st.mass.sum()
    ratio = np.linalg.norm(rel, axis=0) / (5.0 * np.linalg.norm(r[:2], axis=0))
    dp = np.linalg.norm(p1 - p0) / (st.mass.sum() * 0.2)
    dl = np.linalg.norm(l1 - l0) / np.linalg.norm(l0)
    print(f"\nsteps {sol.steps}, most kinetic energy / start {most:.6f}, |dP| / (M v) "
          f"{dp:.1e}, |dL| / L {dl:.1e}, core speed / (r omega) {ratio.min():.3f}-"
          f"{ratio.max():.3f}")
    assert sol.steps <= 310, "the step stays at dt_max"
    assert most < 1.001
    assert dp < 1e-10
    assert dl < 1e-6
    assert np.all(np.abs(ratio - 1.0) < 0.10)
