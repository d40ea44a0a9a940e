"""Implicit elasticity (sim/solids/implicit_elastic.py): the backward-Euler elastic step with
zero-energy-mode control, inside DFSPH's step. What the issue asks to be shown on the
implicit path: the solve's operator is the energy's Hessian, the zero-energy term leaves
affine deformations alone and conserves momentum and angular momentum, absolute
stiffness, objectivity, bending against Euler-Bernoulli, fracture (plasticity: the
load-unload test of tests/test_elastic_sim.py runs on both paths), and a
stiff material stable at the flow step. Coarse bodies (1 cm spacing) keep each run to a
few seconds; the sources and tolerances are given per test.
"""

import numpy as np
import pytest

from sphpipe.sim.solids import elastic
from sphpipe.sim.solids.implicit_elastic import pair_forces

from test_elastic_sim import IMPLICIT, run, solver_for
CUBE = (("cube", [0.12, 0.12, 0.12], [0.18, 0.18, 0.18]),)


PATHS = ["implicit", "corotated"]  # the two implicit strategies (corotated.py: issue 30)


def implicit_solver(tmp_path, path="implicit", **kw):
    """A solver of solver_for's scene on elasticity ``path`` ("explicit": the defaults)."""
    sim = "" if path == "explicit" else IMPLICIT.replace('"implicit"', f'"{path}"')
    return solver_for(tmp_path, sim=sim + kw.pop("sim", ""), **kw)


def zero_energy_forces(sol, x):
    """The zero-energy-mode forces alone (by pid) at positions x (solver order)."""
    imp, el = sol.elastic_solve, sol.elastic
    st = sol.state
    st.x[:] = x
    imp.prepare(st, 0.0)
    b = el.bonds
    out = np.zeros((3, st.n))
    pair_forces(st.x, el.solids.where, el.force_pids, b.offsets, b.nbr, b.rev, b.x0,
                b.active, b.vd, b.vd_rev, np.zeros_like(el.piola), imp.F, b.vol, imp.wgt,
                imp.ak, imp.coef, 1.0, False, imp.rot, imp.ep, out)
    return out


def test_the_solve_applies_the_hessian_of_the_energy(tmp_path):
    """At the rest shape (no stress, so the Hessian has no geometric part) the solve's
    operator Kf(w) = -dt^2 H w must be dt^2 times the derivative of the elastic force
    (stress and zero-energy terms) along w: compared with a central difference of the
    force, to 1e-6 of its size (the difference's own error is O(eps^2) = 1e-12)."""
    sol = implicit_solver(tmp_path)
    imp, st = sol.elastic_solve, sol.state
    x0 = st.x.copy()
    rng = np.random.default_rng(1)
    w = rng.normal(size=(3, st.n))  # by pid
    eps = 1e-6
    forces = []
    for sign in (1.0, -1.0):
        st.x[:] = x0 + sign * eps * w[:, st.pid]  # st.pid: the pid at each solver index
        imp.prepare(st, 0.0)
        forces.append(imp.f.copy())
    derivative = (forces[0] - forces[1]) / (2 * eps)
    st.x[:] = x0
    imp.prepare(st, 0.0)
    dt = 1e-3
    kw = np.zeros_like(w)
    imp.force_increment(w, dt, kw)
    rows = sol.elastic.force_pids
    assert np.abs(imp.coef[rows]).min() > 0, "every particle of a cube is fitted"
    err = np.abs(kw[:, rows] - dt * dt * derivative[:, rows]).max()
    print(f"\nlargest difference {err / np.abs(kw[:, rows]).max():.2e} of the largest entry")
    assert err < 3e-7 * np.abs(kw[:, rows]).max(), err  # measured 6.2e-8


def test_zero_energy_term_leaves_affine_deformations_alone(tmp_path):
    """Any affine deformation (a rotation and a stretch included) is fitted exactly by
    F_i, so the zero-energy forces must vanish (to round-off, 1e-9 of a unit strain's
    force); a random non-affine one must give forces that sum to zero and exert no
    torque (the fit's normal equations): both to 1e-9 of the largest force."""
    sol = implicit_solver(tmp_path)
    x0 = sol.state.x.copy()
    c = x0.mean(axis=1, keepdims=True)
    th = 0.7
    rot = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    a = rot @ np.diag([1.1, 0.95, 1.02]) @ np.array([[1, 0.05, 0], [0, 1, 0.03], [0, 0, 1]])
    rng = np.random.default_rng(0)
    unit = np.abs(zero_energy_forces(sol, x0 + 0.01 * rng.normal(size=x0.shape))).max()
    f_affine = zero_energy_forces(sol, c + a @ (x0 - c) + 0.3)
    assert np.abs(f_affine).max() < 1e-9 * unit
    rng = np.random.default_rng(2)
    x = x0 + 0.002 * rng.normal(size=x0.shape)
    f = zero_energy_forces(sol, x)
    st = sol.state
    xp = np.empty_like(x)
    xp[:, st.pid] = x
    big = np.abs(f).max()
    assert big > 0
    assert np.abs(f.sum(axis=1)).max() < 1e-9 * big
    torque = np.cross((xp - xp.mean(axis=1, keepdims=True)).T, f.T).sum(axis=0)
    assert np.abs(torque).max() < 1e-9 * big * 0.1  # 0.1 m: the body's size


@pytest.mark.parametrize("path", ["explicit"] + PATHS)
def test_a_bar_hanging_under_its_weight_stretches_by_rho_g_L2_over_2E(tmp_path, path):
    """A 16 x 4 x 4 cm bar clamped at x = 0 with gravity along +x (pulling it away from
    the clamp): the tip of a bar stretched by its own weight moves rho g L^2 / (2 E)
    (uniaxial stress rho g (L - x)). Damped to rest, the tip displacement must be within
    5% of it (issue: absolute stiffness F L / (E A) within 5%). L is the free length
    from the clamp's last layer (x = 0.015 m) to the tip layer (0.155 m) plus half a
    spacing at the free end (the particles' volume reaches there)."""
    young = 5e4
    sol = implicit_solver(tmp_path, path=path, young=young, gravity="[9.81, 0.0, 0.0]", damping=500.0,
                          cubes=(("bar", [0.0, 0.13, 0.13], [0.16, 0.17, 0.17]),),
                          extra='clamp = [[0.0, 0.0, 0.0], [0.015, 0.3, 0.3]]\n')
    st = sol.state
    tip = st.pid[st.x[0] > 0.15]
    x_tip = st.x[0, np.isin(st.pid, tip)].mean()
    run(sol, 0.6)
    moved = sol.state.x[0, np.isin(sol.state.pid, tip)].mean() - x_tip
    L = 0.155 + 0.005 - 0.015
    expected = 1000.0 * 9.81 * L * L / (2 * young)
    print(f"\ntip moved {moved * 1e3:.3f} mm, rho g L^2 / (2 E) = {expected * 1e3:.3f} mm, "
          f"ratio {moved / expected:.3f}")
    assert abs(moved / expected - 1.0) < 0.05


def test_a_clamped_cantilever_settles_near_euler_bernoulli(tmp_path):
    """A 16 x 4 x 4 cm bar (four particles thick) clamped at x = 0 sags under gravity;
    damped, it settles. Its tip deflection must be within 15% of Euler-Bernoulli's
    rho g A L^4 / (8 E I) (the issue's tolerance: the beam formula leaves out shear,
    which adds about 7% at L / b = 3.75, Timoshenko). Without zero-energy-mode control
    the same bar is about 1.43x softer (docs/physics.md's explicit figure), printed here."""
    results = {}
    for gamma in (0.5, 0.0):
        sol = implicit_solver(tmp_path, young=1.6e6, gravity="[0.0, 0.0, -9.81]",
                              damping=2000.0,
                              cubes=(("bar", [0.0, 0.13, 0.13], [0.16, 0.17, 0.17]),),
                              extra='clamp = [[0.0, 0.0, 0.0], [0.015, 0.3, 0.3]]\n')
        sol.elastic_solve.gamma[:] = gamma
        st = sol.state
        tip = st.pid[st.x[0] > 0.15]
        z0 = st.x[2, np.isin(st.pid, tip)].mean()
        run(sol, 0.6)
        results[gamma] = z0 - sol.state.x[2, np.isin(sol.state.pid, tip)].mean()
    L, b = 0.15, 0.04
    beam = 1000.0 * 9.81 * b * b * L**4 / (8 * 1.6e6 * b**4 / 12)
    print(f"\ntip {results[0.5] * 1e3:.3f} mm with the control, {results[0.0] * 1e3:.3f} mm "
          f"without; Euler-Bernoulli {beam * 1e3:.3f} mm: ratios {results[0.5] / beam:.3f}, "
          f"{results[0.0] / beam:.3f}")
    assert abs(results[0.5] / beam - 1.0) < 0.15
    assert results[0.0] / beam > 1.25, "the control must be what stiffens the bending"


@pytest.mark.parametrize("path", PATHS)
def test_a_spinning_body_stores_no_strain_and_keeps_its_momenta(tmp_path, path):
    """A cube spun at 5 rad/s in zero gravity (a rigid rotation, which the Green strain
    does not see: objectivity). Over 0.5 s (0.4 turns, 500 steps) on the implicit path:
    the linear momentum stays 0 to round-off (the step's forces are antisymmetric pair
    terms; 1e-12 of m v asserted, 5e-17 measured), the angular momentum within 1e-7
    (conserved by the forces at x, to first order in dt by the linearised part: 2.6e-8
    measured), the kinetic energy within 5e-4 (backward Euler damps strain, and a
    rotation is none: -1.5e-4 measured), and the strain energy below 3e-4 of the kinetic
    (9e-5 measured)."""
    sol = implicit_solver(tmp_path, path=path, young=1e5)
    st = sol.state
    c = st.x.mean(axis=1, keepdims=True)
    w = np.array([0.0, 0.0, 5.0])
    st.v[:] = np.cross(w, (st.x - c).T).T

    def momenta(s):
        x, v, m = s.state.x, s.state.v, s.state.mass
        p = (m * v).sum(axis=1)
        ang = (m * np.cross((x - x.mean(axis=1, keepdims=True)).T, v.T).T).sum(axis=1)
        return p, ang, 0.5 * float((m * (v * v).sum(axis=0)).sum())

    p0, l0, k0 = momenta(sol)
    run(sol, 0.5)
    p1, l1, k1 = momenta(sol)
    strain = float(sol.elastic.energy @ sol.elastic.bonds.vol)
    scale = float(st.mass.sum()) * 5.0 * 0.03
    print(f"\n|dP| / (m v) = {np.abs(p1 - p0).max() / scale:.2e}, dL / L = "
          f"{abs(l1[2] / l0[2] - 1):.2e}, dK / K = {k1 / k0 - 1:.2e}, strain / K = "
          f"{strain / k1:.2e}, steps {sol.steps}")
    assert np.abs(p1 - p0).max() < 1e-12 * scale
    assert abs(l1[2] / l0[2] - 1.0) < 1e-7
    assert abs(k1 / k0 - 1.0) < 5e-4
    assert strain < 3e-4 * k1


def test_a_bar_pulled_apart_fractures_into_two_bodies(tmp_path):
    """Two 6 x 4 x 4 cubes bonded into one bar fly apart at 2 m/s each in zero gravity,
    with a fracture limit of 1.3 (E = 2e4 Pa: their kinetic energy would stretch the bar
    by about 45% if it all became strain): the bonds across the joint break,
    leaving two bodies, while the linear momentum (zero) stays zero to round-off."""
    cubes = (("a", [0.19, 0.13, 0.13], [0.25, 0.17, 0.17]),)
    extra_a = 'velocity = [-2.0, 0.0, 0.0]\nbonded_to = ["b"]\n'
    sol = implicit_solver(tmp_path, young=2e4, cubes=cubes, size=0.5, mat="fracture_limit = 1.3\n",
                          extra=extra_a + """
[[objects]]
name = "b"
shape = "box"
material = "jelly"
min = [0.25, 0.13, 0.13]
max = [0.31, 0.17, 0.17]
velocity = [2.0, 0.0, 0.0]
""")
    st = sol.state
    assert len(set(st.body_id.tolist())) == 1
    p0 = (st.mass * st.v).sum(axis=1)
    run(sol, 0.03)  # each half moves 6 cm: still 13 cm from the walls
    p1 = (sol.state.mass * sol.state.v).sum(axis=1)
    print(f"\nbroken bonds {sol.broken_bonds}, bodies {sorted(set(sol.state.body_id.tolist()))}")
    assert sol.broken_bonds > 0
    assert sorted(set(sol.state.body_id.tolist())) == [0, 1]
    assert np.abs(p1 - p0).max() < 1e-12 * float(st.mass.sum()) * 2.0


@pytest.mark.parametrize("path", PATHS)
def test_a_stiff_block_rests_on_the_floor_at_the_flow_step(tmp_path, path):
    """A 6^3 block of E = 1e7 Pa (P-wave speed 116 m/s) dropped 2 cm onto the floor. The
    explicit path's step is bound by cfl s / c_p = 34 us, and its contact with the floor
    (the equation of state's, sqrt(k) = 10 m/s) by 400 us; on the implicit path both are
    in the elastic solve, and the block must land and come to rest (every particle under
    1 cm/s after 0.5 s: measured, at rest from about 0.35 s; on the corotated path after
    1 s: it bounces on for longer, at rest from about 0.9 s, since its splitting damps
    less than the implicit path's backward Euler about x) with no blow-up, at a mean
    step at least 20x the explicit bound (issue: about ten times; measured 29x: dt_max,
    1 ms, bounds the step), with no particle below the floor's surface layer."""
    sol = implicit_solver(tmp_path, path=path, young=1e7, gravity="[0.0, 0.0, -9.81]", damping=0.0,
                          cubes=(("block", [0.12, 0.12, 0.02], [0.18, 0.18, 0.08]),))
    bounds = set()
    sol.prime()
    while sol.time < (0.5 if path == "implicit" else 1.0):
        sol.step(sol.choose_dt())
        bounds.add(sol.bound)
    m = sol.model
    lam, g = elastic.lame(1e7, 0.3)
    explicit_dt = m.cfl * m.spacing / np.sqrt((lam + 2 * g) / 1000.0)
    mean_dt = sol.time / sol.steps
    vmax = float(np.sqrt((sol.state.v ** 2).sum(axis=0)).max())
    zmin = float(sol.state.x[2].min())
    print(f"\nsteps {sol.steps}, mean dt {mean_dt * 1e6:.0f} us (explicit bound "
          f"{explicit_dt * 1e6:.0f} us, x{mean_dt / explicit_dt:.1f}), max |v| {vmax:.2e} m/s, "
          f"lowest particle z {zmin * 1e3:.1f} mm, bounds {sorted(bounds)}")
    assert mean_dt > 20.0 * explicit_dt
    assert "contact" not in bounds and "elastic" not in bounds
    assert vmax < 0.01
    assert zmin > 0.25 * m.spacing


@pytest.mark.parametrize("path", PATHS)
def test_two_cubes_collide_implicitly_and_keep_their_momentum(tmp_path, path):
    """Two 6^3 cubes (E = 1e5 Pa) meet head-on at 1 m/s each in zero gravity. On the
    implicit path their contact (the equation of state's) is in the elastic solve too
    (implicit_contact.py), as D^T kappa D: pairs exchange equal and opposite forces, so
    the total momentum changes by round-off only (1e-12 of M v asserted; 5e-18
    measured), the cubes stay two bodies and never come closer than 0.3 spacings
    (measured 0.49; explicit 0.42), and neither contact nor the P-wave speed bounds the
    step: the mean step is at least 2.5x the explicit path's P-wave bound (measured: the
    step stays at dt_max, 1 ms, 2.9x). Backward Euler takes energy out of the impact:
    the kinetic energy left is printed (measured 0.31 of before, 0.79 explicit)."""
    extra = 'velocity = [1.0, 0.0, 0.0]\n' + """
[[objects]]
name = "b"
shape = "box"
material = "jelly"
min = [0.125, 0.13, 0.13]
max = [0.185, 0.19, 0.19]
velocity = [-1.0, 0.0, 0.0]
"""
    sol = implicit_solver(tmp_path, path=path, young=1e5, extra=extra,
                          cubes=(("a", [0.06, 0.13, 0.13], [0.12, 0.19, 0.19]),))
    st = sol.state
    mass = float(st.mass.sum())
    p0 = (st.mass * st.v).sum(axis=1)
    k0 = 0.5 * float((st.mass * (st.v ** 2).sum(axis=0)).sum())
    sol.prime()
    gap, bounds = np.inf, set()
    while sol.time < 0.1:
        sol.step(sol.choose_dt())
        bounds.add(sol.bound)
        x, obj = sol.state.x, sol.state.object_id
        gap = min(gap, x[0, obj == 1].min() - x[0, obj == 0].max())
    st = sol.state
    p1 = (st.mass * st.v).sum(axis=1)
    k1 = 0.5 * float((st.mass * (st.v ** 2).sum(axis=0)).sum())
    m = sol.model
    lam, g = elastic.lame(1e5, 0.3)
    explicit_dt = m.cfl * m.spacing / np.sqrt((lam + 2 * g) / 1000.0)
    print(f"\n|dP| / (M v) {np.abs(p1 - p0).max() / mass:.1e}, closest {gap / m.spacing:.2f} S, "
          f"mean dt {sol.time / sol.steps * 1e3:.2f} ms (x{sol.time / sol.steps / explicit_dt:.1f} "
          f"the explicit bound), bounds {sorted(bounds)}, kinetic energy left {k1 / k0:.2f}")
    assert np.abs(p1 - p0).max() < 1e-12 * mass
    assert sorted(set(st.body_id.tolist())) == [0, 1]
    assert gap > 0.3 * m.spacing
    assert "contact" not in bounds and "elastic" not in bounds
    assert sol.time / sol.steps > 2.5 * explicit_dt


@pytest.mark.parametrize("path", PATHS)
def test_a_kinematic_block_pushes_a_cube_without_bounding_the_step(tmp_path, path):
    """A kinematic steel block (a `path`, 0.2 m/s) slides on the floor into a 6^3 cube
    (E = 1e5 Pa) and pushes it 7 cm. A kinematic body follows its path whatever pushes
    it, so its contact with the floor and with the cube bounds no step: the cube's side
    of that contact is in the implicit solve, the block has none (before, fig10's grey
    block held the implicit path at the contact bound cfl s / sqrt(k), 0.078 ms at full
    scale). Asserted: neither contact nor the P-wave speed bounds a step, the mean step
    is at least 2x the contact bound (here 0.4 ms; measured: dt_max, 1 ms, every step),
    the cube is pushed ahead of the block (its centre at least 6 cm on: the block
    advances 7 cm once it meets the cube, less a spacing of contact distance; measured
    8.1 cm), never closer to it than 0.3 spacings (as the colliding cubes; measured
    0.96), and no particle of it moves faster than 3x the block (measured 1.7x)."""
    extra = """
[materials.steel]
rest_density = 7800.0
gas_constant = 100.0
phase = "rigid"

[[objects]]
name = "pusher"
shape = "box"
material = "steel"
min = [0.02, 0.12, 0.0]
max = [0.08, 0.18, 0.06]
path = [[0.0, 0.0, 0.0, 0.0], [0.55, 0.11, 0.0, 0.0]]
"""
    sol = implicit_solver(tmp_path, path=path, young=1e5, gravity="[0.0, 0.0, -9.81]", extra=extra,
                          cubes=(("cube", [0.12, 0.12, 0.0], [0.18, 0.18, 0.06]),))
    st = sol.state
    x0 = st.x[0, st.object_id == 0].mean()
    sol.prime()
    gap, vmax, bounds = np.inf, 0.0, set()
    while sol.time < 0.55:
        sol.step(sol.choose_dt())
        bounds.add(sol.bound)
        x, cube = sol.state.x, sol.state.object_id == 0   # reordered by the cell sort
        gap = min(gap, x[0, cube].min() - x[0, ~cube].max())
        vmax = max(vmax, float(np.sqrt((sol.state.v[:, cube] ** 2).sum(axis=0)).max()))
    m = sol.model
    contact_dt = m.cfl * m.spacing / np.sqrt(100.0)
    mean_dt = sol.time / sol.steps
    moved = st.x[0, st.object_id == 0].mean() - x0
    print(f"\nsteps {sol.steps}, mean dt {mean_dt * 1e3:.2f} ms (x{mean_dt / contact_dt:.1f} the "
          f"contact bound), bounds {sorted(bounds)}, cube moved {moved * 100:.1f} cm, "
          f"closest {gap / m.spacing:.2f} S, fastest {vmax:.2f} m/s")
    assert "contact" not in bounds and "elastic" not in bounds
    assert mean_dt > 2.0 * contact_dt
    assert moved > 0.06
    assert gap > 0.3 * m.spacing
    assert vmax < 3.0 * 0.2


@pytest.mark.parametrize("path", PATHS)
def test_a_checkpointed_implicit_run_goes_on_bit_for_bit(tmp_path, path):
    """The implicit solve's state (last step's velocity change, the CG's warm start, the
    zero-energy residuals' plastic part, the contact list) travels in the checkpoint
    (sim/checkpoint.py, plain HDF5): a solver read back from one written mid-run and
    stepped on gives the same positions to the last bit as the original."""
    from sphpipe.sim import checkpoint
    from sphpipe.sim.frame_stats import FrameStats

    sol = implicit_solver(tmp_path, path=path, young=1e6, gravity="[0.0, 0.0, -9.81]",
                          cubes=(("block", [0.12, 0.12, 0.02], [0.18, 0.18, 0.08]),))
    sol.elastic.yield_strain[:] = 0.001  # plastic flow of strain and residuals too
    run(sol, 0.1)
    from sphpipe.scene.load import load_scene

    (scene,) = tmp_path.glob("*.toml")
    path = tmp_path / "run.h5.ckpt"
    checkpoint.save(path, sol, FrameStats(sol), load_scene(scene), 1)
    copy = checkpoint.load(path)[0]
    # the yield strain set by hand above is not the scene's: it travels as data too
    assert np.array_equal(copy.elastic.yield_strain, sol.elastic.yield_strain)
    for s in (sol, copy):
        for _ in range(20):
            s.step(s.choose_dt())
    assert sol.steps == copy.steps
    assert np.array_equal(sol.state.x, copy.state.x)
    assert np.array_equal(sol.elastic_solve.ep, copy.elastic_solve.ep)


def test_the_progress_line_says_what_bounds_the_step_and_the_elastic_iterations(tmp_path):
    """The progress line (sim/run.FrameStats.summary) of an implicit run names the bound
    of most steps since the last frame and the mean CG iterations of the elastic solve,
    from the same counts as the frame attributes; a falling cube bounds no step by its
    P-wave speed (11.6 m/s at E = 1e5 Pa, the explicit path's bound)."""
    from sphpipe.sim.run import FrameStats

    sol = implicit_solver(tmp_path, young=1e5, gravity="[0.0, 0.0, -9.81]")
    stats = FrameStats(sol)
    sol.prime()
    its = []
    for _ in range(10):
        sol.step(sol.choose_dt())
        stats.add(sol)
        its.append(sol.scheme.stats()["elastic_iterations"])
    a = stats.attrs()
    line = stats.summary()
    print("\n" + line)
    assert a["step_bound"] in ("dt_max", "flow", "force") and a["step_bound"] in line
    assert a["elastic_iterations"] == pytest.approx(np.mean(its)) and np.mean(its) > 0
    assert f" el {a['elastic_iterations']:.1f} " in line


def test_implicit_elasticity_on_wcsph_is_refused_in_one_line(tmp_path):
    """Implicit elasticity is a part of dfsph's step: a scene asking for it with
    solver = "wcsph" gets one line naming the file, the key and what was expected;
    with solver = "auto" it runs on dfsph."""
    from sphpipe.scene import SceneError

    with pytest.raises(SceneError) as err:
        solver_for(tmp_path, sim='solver = "wcsph"\nelasticity = "implicit"\n')
    text = str(err.value)
    assert "\n" not in text and "simulation.elasticity" in text and "dfsph" in text
    sol = solver_for(tmp_path, sim='elasticity = "implicit"\n')
    assert sol.model.solver == "dfsph" and sol.elastic_solve is not None
