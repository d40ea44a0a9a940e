"""Conservation laws of the fluid solver (fluid.py, boundary.py, integrate.py).

- Energy: with no gravity and no viscosity the pressure forces derive from the
  internal energy of fluid and wall particles (one kernel for density and gradient,
  walls with their own equation of state), so kinetic + internal energy is constant
  up to the integrator's error. Tolerance 1% over 0.5 s (~50 acoustic periods); the
  poly6 + spiky pair of Müller 2003 fails it by orders of magnitude (the energy grew
  x1000 in 1 s when we measured it).
- Momentum: fluid-fluid pair forces are antisymmetric bit for bit, so a blob that
  touches no wall keeps its total momentum to round-off (relative 1e-12).
"""

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

# An energy of WCSPH: its equation of state is the internal energy and kick-drift-kick
# Leap-Frog is symplectic; DFSPH (semi-implicit Euler, pressure as a constraint) has no
# such energy to conserve.
TANK = """
name = "closed-tank"
[simulation]
solver = "wcsph"
duration = 0.5
particle_spacing = 0.02
gravity = [0.0, 0.0, 0.0]
artificial_viscosity = 0.0
[container]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.2, 0.3]
open_top = false
[materials.water]
rest_density = 1000.0
gas_constant = 500.0
viscosity = 0.0
[[objects]]
name = "water"
shape = "box"
material = "water"
min = [0.0, 0.0, 0.0]
max = [0.2, 0.2, 0.3]
"""


def _internal_energy(k, rho0, mass, delta):
    """sum_i integral of p/delta^2 d delta for p = k (m delta - rho0), clamped at 0 (J)."""
    d0 = rho0 / mass
    e = k * (mass * np.log(delta / d0) + rho0 / delta - rho0 / d0)
    return float(np.sum(np.where(delta > d0, e, 0.0)))


def _wall_energy(modulus, v0, delta):
    """The same for the walls' p_b = K (delta v0 - 1), clamped at 0 (J)."""
    e = modulus * (v0 * np.log(delta * v0) + 1.0 / delta - v0)
    return float(np.sum(np.where(delta * v0 > 1.0, e, 0.0)))


def _total_energy(solver):
    st, m = solver.state, solver.model
    mats = m.materials
    kin = 0.5 * float(np.sum(st.mass * np.sum(st.v**2, axis=0)))
    fl = _internal_energy(mats.gas_constant[0], mats.rest_density[0], st.mass, st.delta)
    wl = _wall_energy(m.wall_modulus, m.v0, solver.walls.delta)
    return kin, fl + wl


def test_closed_inviscid_tank_conserves_energy(tmp_path):
    p = tmp_path / "tank.toml"
    p.write_text(TANK)
    model, st, walls = build(load_scene(p))
    # a compressional standing wave, 5 cm/s, which the walls must reflect
    st.v[2] = 0.05 * np.sin(np.pi * st.x[2] / 0.3)
    solver = Solver(model, st, walls)
    solver.prime()
    kin0, int0 = _total_energy(solver)
    e0 = kin0 + int0
    exchanged = 0.0
    for k in range(1, 11):
        solver.advance_to(0.05 * k)
        kin, internal = _total_energy(solver)
        exchanged = max(exchanged, internal)
        assert kin + internal == pytest.approx(e0, rel=0.01)
    # the check is not vacuous: a sizeable share of the energy went into compression
    assert exchanged > 0.05 * e0


BLOB = """
name = "free-blob"
[simulation]
duration = 0.2
particle_spacing = 0.02
gravity = [0.0, 0.0, 0.0]
[container]
min = [0.0, 0.0, 0.0]
max = [1.0, 1.0, 1.0]
[materials.water]
rest_density = 1000.0
gas_constant = 500.0
viscosity = 2.0
[[objects]]
name = "blob"
shape = "sphere"
material = "water"
center = [0.5, 0.5, 0.5]
radius = 0.1
velocity = [0.3, -0.2, 0.1]
"""


def test_free_blob_conserves_momentum(tmp_path):
    p = tmp_path / "blob.toml"
    p.write_text(BLOB)
    model, st, walls = build(load_scene(p))
    rng = np.random.default_rng(7)
    st.v += rng.normal(0.0, 0.2, st.v.shape)  # stir it: pressure and viscosity both act
    solver = Solver(model, st, walls)
    p0 = (st.mass * st.v).sum(axis=1)
    scale = float(np.sum(st.mass * np.linalg.norm(st.v, axis=0)))
    stir0 = np.std(st.v - p0[:, None] / st.mass.sum())
    solver.advance_to(0.2)
    assert solver.steps > 100
    p1 = (st.mass * st.v).sum(axis=1)
    assert np.all(np.abs(p1 - p0) < 1e-12 * scale), (p1 - p0) / scale
    # the check is not vacuous: internal forces acted, viscosity damped the stirring
    assert np.std(st.v - p1[:, None] / st.mass.sum()) < 0.5 * stir0
