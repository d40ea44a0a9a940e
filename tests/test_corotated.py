"""Corotated elasticity (sim/solids/corotated.py, Kugelstadt et al. 2021) with the stretch
system's factor (sim/solids/stretch_system.py): the rotation extraction against the polar
decomposition, the assembled matrix against the matrix-free operator it preconditions,
bending against Euler-Bernoulli at two resolutions (and what the zero-energy control
does for it), the hanging bar's stretch, a stiff block at rest at the flow step, and the
momenta of a spinning body. Sources and tolerances are given per test.
"""

import numpy as np
import pytest

from sphpipe.sim.solids import elastic
from sphpipe.sim.solids.corotated import rotations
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


def test_the_assembled_stretch_matrix_is_the_operator_it_preconditions(tmp_path):
    """The stretch system's matrix (stretch_system.assemble: M + dt^2 K_s, K_s the Hessian
    of G |F - R|^2 and of the zero-energy term) applied to a random velocity field must
    equal the solve's matrix-free operator with lam = 0 (corotated.force_increment: the
    same energy's increments, R held) on the free rows, to round-off (1e-10 relative): the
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
damping = 3000.0
zero_energy_control = {gamma}
[[objects]]
name = "bar"
shape = "box"
material = "m"
min = [0.0, {y0}, {z0}]
max = [{x1}, {y1}, {z1}]
clamp = [[0.0, 0.0, 0.0], [{xc}, {cy}, {cz}]]
"""


def cantilever_sag(tmp_path, spacing, gamma, t_end=1.0):
    """Tip deflection (m) of a flat cantilever four particles thick: 8 x 4 spacings in
    section, 36 spacings free (from the clamp's last layer to the tip layer), three
    layers clamped, E = 2e7 Pa, rho = 1000, sagging under its own weight with
    Kelvin-Voigt damping 3000 Pa s, averaged over the last 0.4 s of ``t_end``; and the
    solver."""
    from sphpipe.scene import load_scene
    from sphpipe.sim.model import build
    from sphpipe.sim.solver import Solver

    s = spacing
    geometry = dict(s=s, gamma=gamma, cx=45 * s, cy=12 * s, cz=50 * s, y0=2 * s,
                    y1=10 * s, z0=30 * s, z1=34 * s, x1=39 * s, xc=3 * s)
    path = tmp_path / f"cantilever_{spacing}_{gamma}.toml"
    path.write_text(CANTILEVER.format(**geometry), encoding="utf-8")
    sol = Solver(*build(load_scene(path)))
    st = sol.state
    tip = st.pid[st.x[0] > 38 * s]
    z0 = st.x[2, np.isin(st.pid, tip)].mean()
    sags = run(sol, t_end, lambda q: (z0 - q.state.x[2, np.isin(q.state.pid, tip)].mean(),))
    late = sags[sags[:, 0] > t_end - 0.4, 1]
    return float(late.mean()), sol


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
    than 25% past Euler-Bernoulli (measured +43%): the control is what makes the test
    above pass."""
    sag, _ = cantilever_sag(tmp_path, 0.01, 0.0)
    ratio = sag / euler_bernoulli(0.01)
    print(f"\nwithout the control: ratio {ratio:.3f}")
    assert ratio > 1.25
