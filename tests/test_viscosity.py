"""Implicit viscosity of the incompressible solver (sim/fluid/viscosity.py): backward Euler of
Mueller 2003's viscosity force over the liquid, solved by conjugate gradients.

Facts of the method, not of a tuning: at a step 50x the explicit diffusion bound it
conserves momentum to round-off (its result enters as antisymmetric pair forces) and
only dissipates kinetic energy (backward Euler of a negative semi-definite operator); at
a step far below the bound it gives what the explicit force gives (first order in dt).
"""

import numpy as np

from sphpipe.scene import load_scene
from sphpipe.sim.fluid import incompressible as inc
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

from test_dfsph import BASE, obj, solver_for


def shaken(tmp_path, objects, seed=0):
    """A solver over ``objects`` (zero gravity) with random velocities of 1 m/s scale,
    its neighbours and the solves' roles built."""
    sol = solver_for(tmp_path, objects, gravity="[0.0, 0.0, 0.0]", size=0.6)
    st = sol.state
    rng = np.random.default_rng(seed)
    st.v[:] = rng.normal(0.0, 1.0, st.v.shape)
    sol.scheme.neighbours()
    return sol


def viscous_step(sol, dt):
    """One implicit viscous solve over dt; returns (iterations, the bodies' reaction)."""
    m, st, sc = sol.model, sol.state, sol.scheme
    react = np.zeros_like(st.v)
    it = sc.viscosity.solve(st, sc.list, sol.walls, sc.in_solve, m.h, m.v0, m.wall_friction,
                            dt, react)
    return it, react


def test_a_long_step_conserves_momentum_and_only_dissipates(tmp_path):
    # a liquid block far from the walls (no wall friction acts), random velocities; dt 50x
    # the explicit bound 0.125 s^2 / nu: momentum to 1e-12 of sum m|v|, kinetic energy
    # down (and by a real amount: viscosity at this dt damps the noise strongly), the CG
    # residual at its tolerance
    sol = shaken(tmp_path, obj("blob", "water", [0.2, 0.2, 0.2], [0.36, 0.36, 0.36]))
    m, st = sol.model, sol.state
    dt = 50 * 0.125 * m.spacing**2 / m.nu_max
    p0 = (st.mass * st.v).sum(axis=1)
    scale = (st.mass * np.abs(st.v)).sum()
    e0 = 0.5 * (st.mass * st.v**2).sum()
    it, _ = viscous_step(sol, dt)
    p1 = (st.mass * st.v).sum(axis=1)
    e1 = 0.5 * (st.mass * st.v**2).sum()
    print(f"\ndt {dt:.2e} s ({it} CG iterations, residual {sol.scheme.viscosity.residual:.1e}): "
          f"momentum drift {np.abs(p1 - p0).max() / scale:.1e}, energy {e1 / e0:.3f} of before")
    assert np.abs(p1 - p0).max() <= 1e-12 * scale
    assert e1 < 0.5 * e0
    assert np.isfinite(st.v).all()
    assert sol.scheme.viscosity.residual <= sol.scheme.viscosity.TOLERANCE


def test_a_short_step_gives_the_explicit_force(tmp_path):
    # dt = 1% of the explicit bound: the implicit change of velocity equals dt times the
    # explicit viscous acceleration (incompressible.non_pressure without its implicit
    # flag, gravity 0) to first order in dt nu / s^2: asserted within 5% (the relative
    # size of the neglected terms is ~ dt nu / s^2 x the neighbour count, 0.5%x~8)
    sol = shaken(tmp_path, obj("blob", "water", [0.2, 0.2, 0.2], [0.36, 0.36, 0.36]))
    m, st, sc = sol.model, sol.state, sol.scheme
    nl, w = sc.list, sol.walls
    acc = np.zeros_like(st.v)
    inc.non_pressure(st.x, st.v, nl.off, nl.end, nl.nbr, nl.grad, nl.boff, nl.bend, nl.bnbr,
                     nl.bgrad, w.x, st.mass, st.vol, st.pd, st.mu, st.body_id, st.shield,
                     sc.in_solve, m.h, m.v0, m.wall_friction, m.gravity, False, acc)
    dt = 0.01 * 0.125 * m.spacing**2 / m.nu_max
    v0 = st.v.copy()
    viscous_step(sol, dt)
    dv = st.v - v0
    err = np.linalg.norm(dv - dt * acc) / np.linalg.norm(dt * acc)
    print(f"\nimplicit vs explicit velocity change at 1% of the bound: {err:.2e} relative")
    assert err < 0.05


def test_bodies_take_the_opposite_of_the_liquids_viscous_force(tmp_path):
    # liquid around an elastic block: what the liquid gains, the block's particles lose
    # (their reaction, m_b a_b dt), pair by pair, so liquid + block momentum is conserved
    # to 1e-12 of sum m|v| at 50x the explicit bound
    objects = (obj("blob", "water", [0.2, 0.2, 0.2], [0.4, 0.4, 0.4])
               + obj("rubber", "rubber", [0.4, 0.2, 0.2], [0.5, 0.4, 0.4]))
    sol = shaken(tmp_path, objects)
    m, st = sol.model, sol.state
    dt = 50 * 0.125 * m.spacing**2 / m.nu_max
    liquid = sol.scheme.in_solve
    assert (~liquid & (st.body_id >= 0)).sum() > 0
    scale = (st.mass * np.abs(st.v)).sum()
    p_liquid0 = (st.mass * st.v)[:, liquid].sum(axis=1)
    _, react = viscous_step(sol, dt)
    gain = (st.mass * st.v)[:, liquid].sum(axis=1) - p_liquid0
    given = (st.mass * react * dt)[:, ~liquid].sum(axis=1)
    print(f"\nliquid's viscous momentum gain {gain}, the block's reaction {given}")
    assert np.abs(gain).max() > 1e-6 * scale  # the liquid did pull on the block
    assert np.abs(gain + given).max() <= 1e-12 * scale


def test_a_viscous_liquid_no_longer_bounds_the_step(tmp_path):
    # a sloshing block of a liquid at 200 Pa s (nu = 0.2 m^2/s) at 2 cm spacing: the
    # explicit bound 0.125 s^2 / nu is 2.5e-4 s; its steps are on average more than 4x
    # that, and it stays finite and in the tank for 0.3 s
    text = BASE.format(gravity="[0.0, 0.0, -9.81]", size=0.6).replace(
        "viscosity = 1.0", "viscosity = 200.0") + obj("water", "water", [0.0, 0.0, 0.0],
                                                      [0.3, 0.3, 0.2])
    path = tmp_path / "viscous.toml"
    path.write_text(text, encoding="utf-8")
    sol = Solver(*build(load_scene(path)))
    m = sol.model
    bound = 0.125 * m.spacing**2 / m.nu_max
    assert bound < 3e-4
    sol.advance_to(0.3)
    mean_dt = 0.3 / sol.steps
    print(f"\nmean dt {mean_dt:.2e} s against the explicit bound {bound:.2e} s")
    assert mean_dt > 4 * bound
    assert np.isfinite(sol.state.v).all()


MELT_BESIDE_WATER = """\
name = "melt_beside_water"
[simulation]
solver = "dfsph"
duration = 1.0
particle_spacing = 0.01
[container]
min = [0.0, 0.0, 0.0]
max = [0.8, 0.3, 0.3]
[materials.water]
rest_density = 1000.0
gas_constant = 1000.0
viscosity = 0.001
[materials.wax]
rest_density = 900.0
gas_constant = 1000.0
viscosity = 200.0         # the melt: wax, chocolate and honey are 1 to 1e3 Pa s
phase = "rigid"
melting_point = 330.0
diffusivity = 1e-6
[[objects]]
name = "water"
shape = "box"
material = "water"
min = [0.1, 0.1, 0.0]
max = [0.2, 0.2, 0.08]
[[objects]]
name = "melt"
shape = "box"
material = "wax"
min = [0.6, 0.1, 0.0]
max = [0.7, 0.2, 0.08]
temperature = 360.0
"""


def test_a_melt_keeps_its_own_viscosity_beside_water(tmp_path):
    # A wax above its melting point (liquid, 200 Pa s) and water (1 mPa s) as two equal
    # blocks in one tank: each liquid flows with its own material's viscosity. Measured
    # after 0.4 s: the water's front (90th percentile of the distance from its axis) 21.6
    # spacings out, at the walls, the melt's 7.3 (its block's corners start 7 out: it has
    # barely sagged); the melt's explicit bound 0.125 s^2 rho / mu = 0.055 ms, the mean
    # step 1 ms (dt_max: its viscosity is implicit). Asserted: the water twice as far,
    # the step above 5x the melt's explicit bound.
    path = tmp_path / "melt.toml"
    path.write_text(MELT_BESIDE_WATER, encoding="utf-8")
    sol = Solver(*build(load_scene(path)))
    st, m = sol.state, sol.model
    assert (st.phase == 0).all()  # the wax starts melted
    sol.advance_to(0.4)

    def front(oid):
        sel = st.object_id == oid
        xy = st.x[:2, sel] - st.x[:2, sel].mean(axis=1, keepdims=True)
        return float(np.percentile(np.sqrt((xy**2).sum(axis=0)), 90)) / m.spacing

    bound = 0.125 * m.spacing**2 / m.nu_max
    mean_dt = 0.4 / sol.steps
    print(f"\nfronts: water {front(0):.1f} s, melt {front(1):.1f} s; mean dt {mean_dt:.2e} s, "
          f"the melt's explicit bound {bound:.2e} s")
    assert front(0) >= 2.0 * front(1)
    assert mean_dt >= 5.0 * bound
