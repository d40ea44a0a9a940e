"""Elastic bodies (sim/solids/elastic.py, Solenthaler 2007 §Elastic Bodies): kinematics, the
absolute stiffness, conservation, and the plastic and fracture limits.

Lattice blocks of spacing S with bonds within h = 2 S. Affine deformations x = F X are
imposed directly; their exact answers are continuum mechanics (Green strain
E = (F^T F - I)/2, Saint-Venant-Kirchhoff energy density W = lam/2 tr(E)^2 + G E:E).
Tolerances are stated where they are used; run with -s to see the measured numbers.
"""

import math

import numpy as np
import pytest

from sphpipe.sim.solids import elastic

S = 0.01
H = 2 * S
RHO = 1000.0
E_MOD = 1e5
NU = 0.3


def block(n):
    idx = np.array(np.meshgrid(*[np.arange(k) for k in n], indexing="ij")).reshape(3, -1)
    return idx, np.ascontiguousarray(idx * S, dtype=np.float64)


def setup(n, correct=True, key=None):
    idx, X = block(n)
    m = X.shape[1]
    key = np.zeros(m, dtype=np.int64) if key is None else key
    b = elastic.bond_table(X, key, H)
    elastic.reference_geometry(b, np.full(m, S**3), H, np.full(m, correct))
    return idx, X, b


def evaluate(b, x, young=E_MOD, nu=NU, yield_strain=np.inf, plastic_limit=np.inf, creep=0.0,
             dt=0.0, eps_p=None):
    """(J (3,3,N), strain energy per particle (J), forces (3,N) N, P, eps_p)."""
    m = x.shape[1]
    where = np.arange(m)
    pids = np.arange(m)
    lam, g = elastic.lame(young, nu)
    eps_p = np.zeros((6, m)) if eps_p is None else eps_p
    piola, seq, dens = np.zeros((m, 9)), np.zeros(m), np.zeros(m)
    elastic.strain_stress(x, where, pids, b.offsets, b.nbr, b.x0, b.d, b.active, np.full(m, lam),
                          np.full(m, g), np.full(m, yield_strain), np.full(m, plastic_limit),
                          np.full(m, creep), np.zeros(m), dt, eps_p, np.zeros((6, m)), piola,
                          seq, dens)
    jac = np.zeros((3, 3, m))
    elastic.displacement_gradients(x, where, pids, b.offsets, b.nbr, b.x0, b.d, b.active, jac)
    mass = np.full(m, RHO * S**3)
    acc = np.zeros((3, m))
    elastic.elastic_forces(where, pids, b.offsets, b.nbr, b.vd, b.vd_rev, b.active, piola,
                           mass, acc)
    return jac, dens * b.vol, acc * mass, piola, eps_p


def depth(idx, n):
    """Lattice layers between a site and the nearest face of the block."""
    return np.min(np.minimum(idx, (np.array(n)[:, None] - 1) - idx), axis=0)


A = np.array([[0.010, 0.002, -0.001], [0.000, -0.005, 0.003], [0.001, 0.000, 0.008]])


@pytest.mark.parametrize("correct", [True, False])
def test_affine_deformation_gives_its_gradient_and_green_strain(correct):
    """grad u and the Green strain of x = (I + A) X. Issue: within 2% for interior
    particles with the correction on; without it the errors are reported (and must be
    clearly worse at the surface, which is why the correction is the default)."""
    n = (8, 8, 8)
    idx, X, b = setup(n, correct)
    x = X + A @ X
    jac, _, _, _, _ = evaluate(b, x)
    rel = np.linalg.norm(jac - A[:, :, None], axis=(0, 1)) / np.linalg.norm(A)
    f = np.eye(3)[:, :, None] + jac
    green = 0.5 * (np.einsum("kin,kjn->ijn", f, f) - np.eye(3)[:, :, None])
    fa = np.eye(3) + A
    g_true = 0.5 * (fa.T @ fa - np.eye(3))
    grel = np.linalg.norm(green - g_true[:, :, None], axis=(0, 1)) / np.linalg.norm(g_true)
    inner = depth(idx, n) >= 2
    print(f"\ncorrection={correct}: grad u error interior max {rel[inner].max():.2e}, surface "
          f"max {rel[~inner].max():.2e}; Green strain interior {grel[inner].max():.2e}, "
          f"surface {grel[~inner].max():.2e}")
    if correct:
        # exact for affine motion with the correction: round-off only (docs/physics.md's
        # 1e-13; it was asserted within 2%, issue 18)
        assert rel.max() < 1e-11 and grel.max() < 1e-11
    else:
        assert rel[~inner].max() > 0.1


def _energy(b, x):
    return evaluate(b, x)[1].sum()


def test_strain_energy_of_a_uniaxial_stretch_is_half_E_eps2_V():
    """x = diag(1 + e, 1 - nu e, 1 - nu e) X is uniaxial stress of size E e: the strain
    energy must be E e^2 V / 2 (V = N S^3). Tolerance 10% (issue); measured 0.1%. A slip of
    2 or 4 in the strain or force convention would give 2 or 4 (docs/physics.md)."""
    n = (10, 6, 6)
    _, X, b = setup(n)
    e = 1e-3
    fa = np.diag([1 + e, 1 - NU * e, 1 - NU * e])
    u = _energy(b, fa @ X)
    want = 0.5 * E_MOD * e * e * X.shape[1] * S**3
    print(f"\nstrain energy / (E e^2 V / 2) = {u / want:.5f}")
    assert abs(u / want - 1.0) < 0.1
    # and uniform uniaxial stress: sigma_xx = E e, the others ~0 (second Piola-Kirchhoff)
    _, _, _, piola, _ = evaluate(b, fa @ X)
    sig = np.linalg.inv(fa) @ piola[0].reshape(3, 3)
    assert sig[0, 0] == pytest.approx(E_MOD * e, rel=0.01)
    assert np.abs(sig - np.diag([sig[0, 0], 0, 0])).max() < 0.01 * E_MOD * e


def test_forces_are_minus_the_energy_gradient():
    """F_ji = -dU/du_j: the forces equal the central-difference gradient of the total
    strain energy (relative 1e-5) on a random large deformation. This pins the force's
    factor (the paper's printed 2 would double it)."""
    rng = np.random.default_rng(2)
    _, X, b = setup((5, 4, 4))
    x = X + 0.05 * (A * 10) @ X + rng.normal(0, 0.05 * S, X.shape)
    _, _, f, _, _ = evaluate(b, x)
    eps = 1e-7 * S
    k = rng.choice(x.shape[1], 12, replace=False)
    fd = np.zeros((3, len(k)))
    for c, p in enumerate(k):
        for a in range(3):
            xp, xm = x.copy(), x.copy()
            xp[a, p] += eps
            xm[a, p] -= eps
            fd[a, c] = -(_energy(b, xp) - _energy(b, xm)) / (2 * eps)
    err = np.abs(fd - f[:, k]).max() / np.abs(f[:, k]).max()
    print(f"\nforce vs -dU/dx: max relative error {err:.2e}")
    assert err < 1e-5


def test_internal_forces_sum_to_zero_and_exert_no_torque():
    """Momentum: sum_k f_k = 0 to round-off (each bond pair is antisymmetric). Torque:
    sum_k x_k x f_k = 0, because U depends on F only through F^T F and the corrected
    F is objective (sum_j x_ij d_ij^T = -I exactly). Random deformation plus a rotation."""
    rng = np.random.default_rng(4)
    _, X, b = setup((6, 5, 4))
    a = math.radians(35.0)
    rot = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    x = rot @ (X + 0.3 * A @ X + rng.normal(0, 0.03 * S, X.shape)) + 0.1
    _, _, f, _, _ = evaluate(b, x)
    scale = np.abs(f).max()
    net = np.abs(f.sum(axis=1)).max() / scale
    torque = np.abs(np.cross(x.T, f.T).sum(axis=0)).max() / (scale * np.abs(x).max())
    print(f"\nnet force {net:.1e}, net torque {torque:.1e} (relative)")
    assert net < 1e-12 and torque < 1e-12


@pytest.mark.parametrize("correct", [True, False])
def test_a_rigid_rotation_is_not_a_strain(correct):
    """A body turned by 30 degrees is unstrained. With the correction it is exactly (the
    corrected F is R); the paper's plain gradient sees a strain there, of the order of its
    consistency error, at the surface."""
    idx, X, b = setup((6, 6, 6), correct)
    a = math.radians(30.0)
    rot = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    _, dens, f, _, _ = evaluate(b, rot @ X)
    u = dens.sum() / (X.shape[1] * S**3)  # mean strain energy density, J/m^3
    print(f"\ncorrection={correct}: energy density of a rotation {u:.3e} J/m^3 "
          f"(E = {E_MOD:g} Pa)")
    if correct:
        assert u < 1e-20 * E_MOD
    else:
        assert u > 1e-6 * E_MOD


def test_uniform_stress_is_in_equilibrium_inside():
    """Under a uniform stretch the interior particles (4 layers deep, beyond the reach of
    surface-modified neighbours) feel no force: the stress divergence is zero."""
    n = (12, 12, 12)
    idx, X, b = setup(n)
    _, _, f, _, _ = evaluate(b, (np.eye(3) + A) @ X)
    inner = depth(idx, n) >= 4
    assert inner.sum() >= 64
    ratio = np.abs(f[:, inner]).max() / np.abs(f).max()
    print(f"\ninterior force / largest force: {ratio:.1e}")
    assert ratio < 1e-10


def test_plastic_strain_below_and_above_the_elastic_limit():
    """Below the elastic limit nothing flows (back at F = I the stress is 0: no residual
    strain); above it the excess flows (creep * dt = 1 per step) and a permanent strain
    remains when the load is gone, capped at the plastic limit."""
    _, X, b = setup((6, 6, 6))
    m = X.shape[1]
    shear = np.array([[1.0, 0.004, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # 0.2% strain
    eps_p = np.zeros((6, m))
    for _ in range(5):
        evaluate(b, shear @ X, yield_strain=0.01, plastic_limit=0.05, creep=1e3, dt=1e-3,
                 eps_p=eps_p)
    assert np.abs(eps_p).max() == 0.0
    _, dens, _, _, _ = evaluate(b, X, yield_strain=0.01, plastic_limit=0.05, eps_p=eps_p)
    assert dens.max() == 0.0
    big = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # 5% shear strain
    for _ in range(5):
        evaluate(b, big @ X, yield_strain=0.01, plastic_limit=0.02, creep=1e3, dt=1e-3,
                 eps_p=eps_p)
    norm = np.sqrt((eps_p[:3] ** 2).sum(axis=0) + 2 * (eps_p[3:] ** 2).sum(axis=0))
    print(f"\nplastic strain norm after the big load: {norm.min():.4f}..{norm.max():.4f}")
    assert np.all(norm > 0.015) and np.all(norm <= 0.02 + 1e-12)
    _, dens, _, _, _ = evaluate(b, X, yield_strain=0.01, plastic_limit=0.02, eps_p=eps_p)
    assert dens.min() > 0.0, "unloaded, the plastic strain leaves a residual stress"


def test_bonds_never_join_two_objects_and_components_count_bodies():
    """Two touching blocks with different object ids: no bond between them, two bodies;
    bonds are symmetric (rev points back)."""
    idx, X = block((8, 4, 4))
    key = (idx[0] >= 4).astype(np.int64)
    b = elastic.bond_table(X, key, H)
    rows = np.repeat(np.arange(X.shape[1]), np.diff(b.offsets))
    assert np.all(key[rows] == key[b.nbr])
    assert np.all(b.nbr[b.rev] == rows) and np.all(b.rev[b.rev] == np.arange(len(b.nbr)))
    body = elastic.components(b, np.ones(X.shape[1], dtype=bool))
    assert sorted(set(body.tolist())) == [0, 1] and np.all(body == key)


def test_a_bar_stretched_past_the_fracture_limit_breaks_in_two():
    """Pull the right half of a 12 x 3 x 3 bar 1 S away: every bond across the cut
    stretches by sqrt(7/4) = 1.32 or more, past the 1.2 limit, and breaks; two bodies
    remain. Pulling 0.1 S stretches none past 1.2 (at most 1.1) and breaks nothing."""
    from types import SimpleNamespace

    from sphpipe.sim.solids.bodies import SolidBodies
    from sphpipe.sim.solids.elastic_forces import ElasticForces
    from sphpipe.sim.solids.rigid import RigidBodies
    from sphpipe.sim.model import Materials, State

    idx, X = block((12, 3, 3))
    m = X.shape[1]
    st = State(m)
    st.x[:] = X
    st.mass[:] = RHO * S**3
    st.phase[:] = 1  # elastic
    st.stiff[:] = 1.0
    lam, g = elastic.lame(E_MOD, NU)

    def arr(v, dtype=float):
        return np.array([v], dtype=dtype)

    mats = Materials(names=("bar",), rest_density=arr(RHO), gas_constant=arr(100.0),
                     viscosity=arr(0.0), elastic=arr(True, bool), lame_lambda=arr(lam),
                     shear_modulus=arr(g), elastic_limit=arr(np.inf),
                     plastic_limit=arr(np.inf), creep=arr(1.0), fracture_limit=arr(1.2),
                     gradient_correction=arr(True, bool))
    model = SimpleNamespace(materials=mats, h=H, spacing=S, object_group=None, object_paths=None,
                            elasticity="explicit")
    rigid = RigidBodies(st.n, S)
    solids = SolidBodies(model, st, rigid)
    forces = ElasticForces(model, st, solids)
    solids.recount(st)
    assert len(set(st.body_id.tolist())) == 1

    def fracture():
        k = forces.break_stretched(st)
        if k:
            forces.refresh()
            solids.recount(st)
        return k

    right = idx[0] >= 6
    st.x[0, right] += 0.1 * S
    assert fracture() == 0
    st.x[0, right] += 0.9 * S
    broken = fracture()
    print(f"\nbroken bonds: {broken}")
    assert broken > 0
    assert sorted(set(st.body_id.tolist())) == [0, 1]
    assert np.all(st.body_id[right] == st.body_id[right][0])
    assert np.all(st.body_id[~right] != st.body_id[right][0])


def test_a_bar_under_an_end_load_stretches_by_FL_over_EA():
    """Absolute stiffness under a load (issue: delta = F L / (E A) within 10%). A bar of
    21 x 5 x 5 particles, its first layer held, its last layer pulled along x by F (shared
    equally), is brought to static equilibrium by minimising strain energy minus the work
    of the load (L-BFGS on the exact forces, which are -dU/dx: test above). L is the
    distance between the held and the pulled layer, A the cross-section the 5 x 5
    particles own (25 S^2). The held face cannot contract sideways, which stiffens the
    bar near it a little; the rest is uniaxial stress."""
    from scipy.optimize import minimize

    n = (21, 5, 5)
    idx, X, b = setup(n)
    held, pulled = idx[0] == 0, idx[0] == n[0] - 1
    free = ~held
    area, length = n[1] * n[2] * S * S, (n[0] - 1) * S
    force = E_MOD * 1e-3 * area  # a strain of about 1e-3: small strain
    f_ext = np.zeros_like(X)
    f_ext[0, pulled] = force / pulled.sum()
    scale = 1e-3 * S  # displacements in units of the expected per-spacing stretch

    def work(q):
        x = X.copy()
        x[:, free] += scale * q.reshape(3, -1)
        _, dens, f, _, _ = evaluate(b, x)
        u = dens.sum() - np.sum(f_ext * (x - X))
        grad = -(f + f_ext)[:, free].ravel() * scale
        return u / (force * scale), grad / (force * scale)

    res = minimize(work, np.zeros(3 * free.sum()), jac=True, method="L-BFGS-B",
                   options={"maxiter": 5000, "gtol": 1e-10, "ftol": 1e-15})
    q = res.x.reshape(3, -1)
    delta = np.zeros(X.shape[1])
    delta[free] = scale * q[0]
    stretch = delta[pulled].mean()
    want = force * length / (E_MOD * area)
    print(f"\nstretch under F = {force:.3g} N: {stretch * 1e6:.3f} um, F L / (E A) = "
          f"{want * 1e6:.3f} um, ratio {stretch / want:.4f} ({res.nit} iterations)")
    assert res.success
    assert abs(stretch / want - 1.0) < 0.1


def test_forces_follow_the_particles_through_a_reordering():
    """The solver re-sorts particles by grid cell every step while the bond table stays in
    pid order: with positions in a shuffled solver order and unequal masses (a block of
    two materials), every particle must get the same acceleration f / m as unshuffled.
    (A mass read by solver index instead of pid once gave the wrong particle's mass.)"""
    rng = np.random.default_rng(7)
    _, X, b = setup((5, 4, 4))
    m = X.shape[1]
    x = X + 0.02 * A @ X * 10 + rng.normal(0, 0.02 * S, X.shape)
    mass = np.where(np.arange(m) % 2 == 0, 1.0, 0.9) * RHO * S**3
    lam, g = elastic.lame(E_MOD, NU)
    pids = np.arange(m)

    def accel(order):
        where = np.empty(m, dtype=np.int64)
        where[order] = np.arange(m)  # pid order[k] sits at solver index k
        xs = np.ascontiguousarray(x[:, order])
        piola = np.zeros((m, 9))
        elastic.strain_stress(xs, where, pids, b.offsets, b.nbr, b.x0, b.d, b.active,
                              np.full(m, lam), np.full(m, g), np.full(m, np.inf),
                              np.full(m, np.inf), np.zeros(m), np.zeros(m), 0.0,
                              np.zeros((6, m)), np.zeros((6, m)), piola, np.zeros(m),
                              np.zeros(m))
        acc = np.zeros((3, m))
        elastic.elastic_forces(where, pids, b.offsets, b.nbr, b.vd, b.vd_rev, b.active,
                               piola, mass, acc)
        return acc[:, where]  # back to pid order

    plain = accel(np.arange(m))
    shuffled = accel(rng.permutation(m))
    assert np.abs(plain).max() > 0
    assert np.allclose(shuffled, plain, rtol=1e-12, atol=1e-12 * np.abs(plain).max())
