"""Heat diffusion (sim/thermal/heat.py, Solenthaler 2007 Eq. 21 in Brookshaw's form), sources and
ambient cooling, against the heat equation's analytic solutions.

The particles are held (a fixed block): heat is stepped on its own at its stability
bound dt = 0.1 s^2 / c, so the tests measure the heat scheme and not the flow. Sources
and tolerances per test; run with -s for the measured numbers.
"""

import math

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

S = 0.01

SCENE = """\
name = "heat_test"

[simulation]
duration = 1.0
particle_spacing = 0.01
gravity = [0.0, 0.0, 0.0]

[container]
min = [0.0, 0.0, 0.0]
max = [{size}, {size}, {height}]

[heat]
surface_cooling = {cooling}
ambient_temperature = 280.0

[materials.metal]
rest_density = 1000.0
gas_constant = 100.0
diffusivity = {c}

[[objects]]
name = "block"
shape = "box"
material = "metal"
fixed = true
min = {lo}
max = {hi}
temperature = 300.0
{extra}"""


HOT_FLOOR = """
[[heat_sources]]
name = "hot_floor"
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 0.0]
temperature = 400.0
"""


def held_block(tmp_path, n, c=1e-3, cooling=0.0, extra="", size=None, lo=None, height=None):
    size = size if size is not None else n * S + 0.02
    lo = lo if lo is not None else [0.01, 0.01, 0.01]
    hi = [v + n * S for v in lo]
    if height is not None:
        hi[2] = lo[2] + height
    text = SCENE.format(size=size, height=height or size, cooling=cooling, c=c, lo=lo,
                        hi=hi, extra=extra)
    path = tmp_path / f"heat_{abs(hash(text))}.toml"
    path.write_text(text, encoding="utf-8")
    model, st, bx = build(load_scene(path))
    sol = Solver(model, st, bx)
    sol.prime()
    return sol


def heat_step(sol, dt, t, force=False):
    """One heat pass as the solver's step takes it, over its pair list."""
    sol.heat.step(sol.ctx, dt, t, force)


def run_heat(sol, t_end, t0=0.0):
    """Heat steps alone (the particles are held) at the heat bound; returns the time."""
    dt = 0.1 * S * S / sol.model.heat.diffusivity_max
    t = t0
    while t < t_end - 1e-12:
        step = min(dt, t_end - t)
        heat_step(sol, step, t + step)
        t += step
    return t


def test_the_laplacian_of_a_quadratic_is_exact_inside():
    """Brookshaw's sum estimates lap T: for T = x^2 + 2 y^2 - z^2 (lap T = 4 K/m^2) it must
    give 4 at particles two or more layers inside a lattice block (2%)."""
    import tempfile
    from pathlib import Path

    sol = held_block(Path(tempfile.mkdtemp()), 10, c=1.0)
    st = sol.state
    x, y, z = st.x
    st.temperature[:] = x**2 + 2 * y**2 - z**2
    heat_step(sol, 0.0, 0.0, force=True)
    depth = np.min(np.minimum(st.x - 0.01, 0.11 - st.x), axis=0) / S
    inner = depth > 2.0
    lap = sol.heat.rate[inner]
    print(f"\nlap T inside: {lap.min():.4f} .. {lap.max():.4f} (4 expected), "
          f"{inner.sum()} particles")
    assert inner.sum() >= 100
    assert np.abs(lap / 4.0 - 1.0).max() < 0.02


def test_a_gaussian_spreads_as_the_heat_equation_says_and_heat_is_conserved(tmp_path):
    """A Gaussian hot spot (sigma0 = 2.5 S) in a held 20^3 block: the heat equation's
    solution T = T0 + A (s0^2/s^2)^(3/2) exp(-r^2 / 2 s^2), s^2 = s0^2 + 2 c t (Carslaw &
    Jaeger 1959) must hold within 5% of the temperature range (issue) when the variance has
    doubled, and with no sources sum m T is conserved to 1e-8 relative (issue)."""
    sol = held_block(tmp_path, 20, c=1e-3)
    st = sol.state
    centre = 0.01 + 10 * S - 0.5 * S
    r2 = ((st.x - centre) ** 2).sum(axis=0)
    s0, amp, base = 2.5 * S, 100.0, 300.0
    st.temperature[:] = base + amp * np.exp(-r2 / (2 * s0**2))
    heat0 = np.sum(st.mass * st.temperature)
    t = run_heat(sol, s0**2 / (2 * 1e-3))  # until s^2 = 2 s0^2
    s2 = s0**2 + 2 * 1e-3 * t
    want = base + amp * (s0**2 / s2) ** 1.5 * np.exp(-r2 / (2 * s2))
    err = np.abs(st.temperature - want).max() / amp
    drift = abs(np.sum(st.mass * st.temperature) / heat0 - 1.0)
    print(f"\nt = {t:.3f} s: peak {st.temperature.max():.2f} K (analytic {want.max():.2f}); "
          f"max error {err * 100:.2f}% of the range; heat drift {drift:.1e}")
    assert err < 0.05
    assert drift < 1e-8


def test_a_hot_floor_heats_a_column_as_erf_says(tmp_path):
    """A held column 6 x 6 x 30 S on a floor held at 400 K (a heat source over the floor
    wall; the side walls are adiabatic, so the problem is 1-D): the semi-infinite solution
    T = T_h - (T_h - T0) erf(d / (2 sqrt(c t))) (Carslaw & Jaeger 1959, 2.4) holds within
    5% of the range (issue) at t = 1.6 s, when the heat has gone about 4 S in and the top
    is still at T0. d is the distance from the wall's first layer (z = -S/2), the nearest
    particles held at T_h: measured from z = 0 instead the error is 7%."""
    extra = HOT_FLOOR
    text_n = 6
    sol = held_block(tmp_path, text_n, c=1e-3, extra=extra, lo=[0.0, 0.0, 0.0],
                     size=text_n * S, height=30 * S)
    st = sol.state
    t = run_heat(sol, 1.6)
    z = st.x[2]
    want = 400.0 - 100.0 * np.vectorize(math.erf)((z + 0.5 * S) / (2 * math.sqrt(1e-3 * t)))
    err = np.abs(st.temperature - want).max() / 100.0
    layer = [st.temperature[np.abs(z - (k + 0.5) * S) < 1e-6].mean() for k in range(6)]
    ref = [want[np.abs(z - (k + 0.5) * S) < 1e-6].mean() for k in range(6)]
    print(f"\nlayers {np.round(layer, 1)} K; erf {np.round(ref, 1)} K; max error "
          f"{err * 100:.2f}% of the range")
    assert err < 0.05


def test_a_source_heats_only_while_it_is_on(tmp_path):
    """A source on [0, 0.1 s] adds heat to the block; from 0.1 s on it is off and the
    total heat stays constant to 1e-8 (the walls are adiabatic again)."""
    extra = HOT_FLOOR + "schedule = [[0.0, 0.1]]\n"
    sol = held_block(tmp_path, 8, c=1e-3, extra=extra, lo=[0.01, 0.01, 0.0])
    st = sol.state
    q0 = np.sum(st.mass * st.temperature)
    t = run_heat(sol, 0.1)
    q1 = np.sum(st.mass * st.temperature)
    run_heat(sol, 0.3, t0=t)
    q2 = np.sum(st.mass * st.temperature)
    print(f"\nheat gained while on: {(q1 - q0):.3f} kg K; after: {abs(q2 / q1 - 1):.1e} relative")
    assert q1 > q0 + 1e-3 * q0 * 1e-3
    assert abs(q2 / q1 - 1.0) < 1e-8


def test_ambient_cooling_acts_on_the_surface_only(tmp_path):
    """With no diffusion (c = 0) and surface cooling of 5 /s towards 280 K, a 300 K block's
    inside keeps its temperature exactly while its faces cool (the length of their
    surface normal weights the rate: a whole surface on a lattice's face and corner)."""
    sol = held_block(tmp_path, 8, c=0.0, cooling=5.0)
    st = sol.state
    dt = 1e-3
    for k in range(100):
        heat_step(sol, dt, (k + 1) * dt)
    depth = np.min(np.minimum(st.x - 0.01, 0.09 - st.x), axis=0) / S
    inner = depth > 2.0
    face = depth < 0.6
    print(f"\ninside {st.temperature[inner].min():.3f}..{st.temperature[inner].max():.3f} K; "
          f"surface {st.temperature[face].min():.2f}..{st.temperature[face].max():.2f} K")
    assert np.all(st.temperature[inner] == 300.0)
    assert st.temperature[face].max() < 299.0
    assert st.temperature.min() > 280.0


def test_heat_is_sub_cycled_within_its_bound(tmp_path):
    """The heat pass runs every few flow steps with their summed time step, never more
    than its bound 0.1 s^2 / c (sim/thermal/heat.py); a frame time catches up (advance_to)."""
    sol = held_block(tmp_path, 4, c=1e-3)
    heat = sol.heat
    assert heat.interval == pytest.approx(0.1 * S * S / 1e-3)
    runs, longest = 0, 0.0
    for _ in range(200):
        before = heat.pending
        dt = sol.choose_dt()
        sol.step(dt)
        if heat.ran:
            runs += 1
            longest = max(longest, before + dt)
        assert heat.pending <= heat.interval
    print(f"\n200 flow steps of {dt * 1e3:.3f} ms: {runs} heat steps, longest "
          f"{longest * 1e3:.3f} ms (bound {heat.interval * 1e3:.3f} ms)")
    assert 0 < runs < 200 and longest <= heat.interval * (1 + 1e-12)
    sol.advance_to(sol.time + 0.0105)
    assert heat.pending == 0.0


def test_a_flow_step_longer_than_the_heat_bound_is_split_within_it(tmp_path):
    """The incompressible solver's steps can be longer than the heat bound (dt_max 5 ms
    against 0.1 s^2 / c = 1 ms here at c = 1e-2; 20 bounds per pass): a heat pass over
    such a step takes
    equal sub-steps within the bound, so the Gaussian of the test above still spreads as
    the heat equation says (5% of the range, Carslaw & Jaeger 1959), heat is conserved
    (1e-8) and no temperature leaves the initial range (the maximum principle; one
    explicit step of 20x the bound is unstable: the issue measured +-3e251 K in 300 steps
    of a diffusivity of 1 m^2/s)."""
    c = 1e-2
    sol = held_block(tmp_path, 20, c=c)
    st, heat = sol.state, sol.heat
    centre = 0.01 + 10 * S - 0.5 * S
    r2 = ((st.x - centre) ** 2).sum(axis=0)
    s0, amp, base = 2.5 * S, 100.0, 300.0
    st.temperature[:] = base + amp * np.exp(-r2 / (2 * s0**2))
    heat0 = np.sum(st.mass * st.temperature)
    big = 20.0 * heat.interval
    t_end = 3.0 * s0**2 / (2 * c)  # until s^2 = 4 s0^2
    t, passes = 0.0, 0
    while t < t_end - 1e-12:
        step = min(big, t_end - t)
        heat_step(sol, step, t + step)
        passes += heat.ran
        t += step
    s2 = s0**2 + 2 * c * t
    want = base + amp * (s0**2 / s2) ** 1.5 * np.exp(-r2 / (2 * s2))
    err = np.abs(st.temperature - want).max() / amp
    drift = abs(np.sum(st.mass * st.temperature) / heat0 - 1.0)
    print(f"\n{passes} heat passes of 20 bounds each: max error {err * 100:.2f}% of the range, "
          f"heat drift {drift:.1e}, T in [{st.temperature.min():.2f}, {st.temperature.max():.2f}]")
    assert passes >= 4
    assert err < 0.05
    assert drift < 1e-8
    assert base - 1e-9 <= st.temperature.min() and st.temperature.max() <= base + amp + 1e-9


POOL = """\
name = "pool_cooling"

[simulation]
duration = 0.5
particle_spacing = 0.01
solver = "{solver}"

[container]
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.2]

[heat]
surface_cooling = 5.0
ambient_temperature = 280.0
cooling_schedule = [[0.3, 1.0]]

[materials.water]
rest_density = 1000.0
gas_constant = 400.0
viscosity = 1.0

[[objects]]
name = "pool"
shape = "box"
material = "water"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.06]
temperature = 300.0
"""


@pytest.mark.parametrize("solver", ["wcsph", "dfsph"])
def test_the_air_cools_a_resting_pool_at_its_surface(tmp_path, solver):
    """A 300 K pool settles for 0.3 s, then the air (280 K, 5 /s, no diffusion) cools it
    for 0.2 s: the top layer cools towards exp(-1) of the way, 287.4 K for a whole
    surface (asserted below 292 K; measured 285.0 K wcsph, 289.6 K dfsph), the pool two
    spacings below its top keeps 300 K (within 0.1 K). The weight of before, the
    number-density deficit, understates a resting surface, which packs towards the rest
    density (pressure is clamped at 0): measured 0.23 (wcsph) and 0.25 (dfsph) on this top
    layer (asserted below 0.5), which would leave it at 296 K; on fig12_shell's resting
    chocolate at full scale it was 0.00-0.08 and the top never froze. The surface
    normal's length does not depend on that packing."""
    path = tmp_path / "pool.toml"
    path.write_text(POOL.format(solver=solver), encoding="utf-8")
    model, st, bx = build(load_scene(path))
    sol = Solver(model, st, bx)
    sol.advance_to(0.3)
    z = st.x[2]
    top = z > z.max() - 0.5 * S
    deficit = np.clip(2.0 * (1.0 - st.delta * model.v0), 0.0, 1.0)
    sol.advance_to(0.5)
    z = st.x[2]
    deep = z < z.max() - 2.0 * S
    t_top = st.temperature[top].mean()
    print(f"\n{solver}: number-density deficit weight on the top layer {deficit[top].mean():.3f}; "
          f"top layer {t_top:.2f} K, two spacings down {st.temperature[deep].min():.3f} K")
    assert t_top < 292.0
    assert st.temperature[deep].min() > 299.9
    assert deficit[top].mean() < 0.5
