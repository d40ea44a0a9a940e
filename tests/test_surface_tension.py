"""Surface tension and adhesion (sim/fluid/surface_tension.py, Akinci, Akinci, Teschner 2013)
on both pressure solvers: what the model is for, measured on small drops.

- A drop of a cohesive liquid on a floor settles into a puddle several spacings high with
  a rim; without cohesion the same drop runs out into a film one particle thick to the
  walls (Akinci 2013, Figs. 1 and 7: "Wetting and non-wetting" drops).
- Adhesion pulls the liquid over the floor: the same drop spreads further with it
  (Akinci 2013, Fig. 8, contact angles falling with the adhesion coefficient).
- A cube of liquid in zero gravity relaxes into a sphere (the minimal surface; Akinci
  2013, Fig. 6, and the classic test of every surface-tension model).
- Every pair force is antisymmetric: total momentum is conserved to round-off.

The tolerances are set from the measured values printed by each test, with margins of a
spacing or more, far from the outcome without the effect.
"""

import functools

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

S = 0.01  # spacing (m)

SCENE = """\
name = "surface_tension_test"
[simulation]
solver = "{solver}"
duration = 1.0
particle_spacing = 0.01
gravity = {gravity}
dt_max = 0.005
[container]
min = [0.0, 0.0, 0.0]
max = [0.6, 0.6, 0.3]
[materials.melt]
rest_density = 1000.0
gas_constant = 1000.0
viscosity = 0.5
surface_tension = {gamma}
adhesion = {beta}
[materials.rubber]
rest_density = 1000.0
gas_constant = 1000.0
phase = "elastic"
youngs_modulus = 1e5
[materials.stone]
rest_density = 2000.0
gas_constant = 1000.0
phase = "rigid"
[[objects]]
name = "drop"
shape = "box"
material = "melt"
min = {lo}
max = {hi}
"""

DROP = ([0.25, 0.25, 0.0], [0.35, 0.35, 0.08])   # 10 x 10 x 8 particles on the floor
CUBE = ([0.25, 0.25, 0.1], [0.35, 0.35, 0.2])    # 10^3 particles, mid-air


def solver(tmp_path, gamma, beta, box=DROP, solver="dfsph", gravity="[0.0, 0.0, -9.81]",
           extra=""):
    path = tmp_path / f"st_{solver}_{gamma}_{beta}.toml"
    path.write_text(SCENE.format(solver=solver, gravity=gravity, gamma=gamma, beta=beta,
                                 lo=list(box[0]), hi=list(box[1])) + extra, encoding="utf-8")
    model, st, bx = build(load_scene(path))
    return Solver(model, st, bx)


def shape(st):
    """Height of the puddle (90th percentile of the particle centres' z), its footprint
    (90th percentile of the distance from its vertical axis) and the height of its rim
    (the same percentile of z over the outer tenth of the footprint), in spacings."""
    xy = st.x[:2] - st.x[:2].mean(axis=1, keepdims=True)
    r = np.sqrt((xy**2).sum(axis=0))
    r90 = np.percentile(r, 90)
    rim = (r >= 0.9 * r90) & (r <= r90)
    return (float(np.percentile(st.x[2], 90)) / S, float(r90) / S,
            float(np.percentile(st.x[2, rim], 90)) / S)


@functools.lru_cache(maxsize=None)
def settled(gamma, beta, solver="dfsph", t=0.6):
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        sol = globals()["solver"](Path(d), gamma, beta, solver=solver)
        sol.advance_to(t)
    return shape(sol.state) + (sol.bound, float(np.abs(sol.state.v).max()))


@pytest.mark.parametrize("solver_name", ["dfsph", "wcsph"])
def test_a_cohesive_drop_settles_with_a_rim(solver_name):
    # measured (dfsph, 0.6 s): gamma 1 -> height 2.8 s, footprint 8.5 s, rim (the outer
    # tenth of the footprint) 2.2 s: a rounded edge, not a tapering film; gamma 0 -> height
    # 0.3 s (a film one particle thick: every centre in the bottom layer), footprint 38 s
    # (at the walls), rim 0.2 s. wcsph (0.4 s): the same puddle within a tenth of a
    # spacing; its film 0.6 s high, 21.6 s out, rim 0.5 s, still spreading. Asserted:
    # with cohesion at least 2 spacings high, a rim of 1.5, within 12 spacings; without
    # (dfsph; on wcsph the film is the solver as it always was, and make test stays under
    # its 10 minutes), at most a spacing high at the middle and the rim, twice as wide.
    t = 0.6 if solver_name == "dfsph" else 0.4
    h1, r1, rim1, bound, _ = settled(1.0, 0.0, solver_name, t)
    print(f"\n{solver_name} t {t}: gamma 1: height {h1:.2f} s, footprint {r1:.2f} s, rim "
          f"{rim1:.2f} s (bound {bound})")
    assert h1 >= 2.0 and r1 <= 12.0 and rim1 >= 1.5
    if solver_name == "dfsph":
        h0, r0, rim0, _, _ = settled(0.0, 0.0, solver_name, t)
        print(f"gamma 0: height {h0:.2f} s, footprint {r0:.2f} s, rim {rim0:.2f} s")
        assert h0 <= 1.0 and r0 >= 2.0 * r1 and rim0 <= 1.0


def test_adhesion_spreads_the_drop():
    # the same cohesive drop with adhesion beta = 20 to the floor: measured footprint 29 s
    # against 8.5 s without, height 0.5 s against 2.8 s (it wets the floor); asserted:
    # half as far again and lower by a spacing
    h0, r0, _, _, _ = settled(1.0, 0.0)
    h1, r1, _, _, _ = settled(1.0, 20.0)
    print(f"\nbeta 0: height {h0:.2f} s, footprint {r0:.2f} s; beta 20: height {h1:.2f} s, "
          f"footprint {r1:.2f} s")
    assert r1 >= 1.5 * r0
    assert h1 <= h0 - 1.0


def _radii(st):
    c = st.x.mean(axis=1, keepdims=True)
    return np.sqrt(((st.x - c) ** 2).sum(axis=0))


def test_a_cube_in_zero_gravity_becomes_a_sphere(tmp_path):
    # 10^3 particles: the cube's corner centres lie 0.078 m from its centre, a sphere of its
    # volume has R = 0.1 (3 / 4 pi)^(1/3) = 0.062 m. Measured after 0.5 s: farthest centre
    # 0.0624 m with gamma 1 (the corners pulled in), 0.078 m without (the cube stays: no
    # force acts on it). Asserted: within 5% of R, and the control within 2% of the corner.
    R = 0.1 * (3.0 / (4.0 * np.pi)) ** (1.0 / 3.0)
    got = {}
    for gamma in (1.0, 0.0):
        sol = solver(tmp_path, gamma, 0.0, box=CUBE, gravity="[0.0, 0.0, 0.0]")
        corner = _radii(sol.state).max()
        sol.advance_to(0.5)
        got[gamma] = _radii(sol.state).max()
    print(f"\nfarthest centre: gamma 1 {got[1.0]:.4f} m, gamma 0 {got[0.0]:.4f} m; sphere "
          f"R {R:.4f} m, cube corner {corner:.4f} m")
    assert abs(got[1.0] - R) <= 0.05 * R
    assert abs(got[0.0] - corner) <= 0.02 * corner


def test_the_forces_conserve_momentum_with_bodies(tmp_path):
    # A liquid blob touching an elastic and a rigid block in mid-air, cohesion and
    # adhesion on: the sum of m a over every particle of the surface-tension forces alone
    # is 0 to round-off (1e-13 of sum m |a|), while each block's share is far from 0
    # (adhesion moves momentum between the liquid and the bodies; the two blocks sit on
    # opposite sides, so the liquid's own share nearly cancels).
    extra = """
[[objects]]
name = "rubber"
shape = "box"
material = "rubber"
min = [0.35, 0.25, 0.1]
max = [0.41, 0.35, 0.2]
[[objects]]
name = "stone"
shape = "box"
material = "stone"
min = [0.19, 0.25, 0.1]
max = [0.25, 0.35, 0.2]
"""
    sol = solver(tmp_path, 1.0, 20.0, box=CUBE, gravity="[0.0, 0.0, 0.0]", extra=extra)
    sol.prime()
    st, sc = sol.state, sol.scheme
    a = np.zeros_like(st.a)
    sol.surface_tension.add(st, sc.list, sol.walls, sol.model, a)
    f = st.mass * a
    scale = np.abs(f).sum()
    total = np.abs(f.sum(axis=1)).max()
    shares = [abs(float(f[0, st.object_id == oid].sum())) for oid in (1, 2)]
    print(f"\nsum m|a| {scale:.3e} N, |sum m a| {total:.2e} N, the blocks' x shares "
          f"{shares[0]:.3e}, {shares[1]:.3e} N")
    assert total <= 1e-13 * scale
    assert min(shares) >= 1e-3 * scale


def test_a_run_with_cohesion_conserves_momentum(tmp_path):
    # 30 dfsph steps of a mid-air blob with random velocities (zero gravity, no wall within
    # reach): pressure, viscosity and surface tension all act in antisymmetric pairs, so
    # sum m v stays what it was to 1e-12 of sum m |v|
    sol = solver(tmp_path, 1.0, 0.0, box=CUBE, gravity="[0.0, 0.0, 0.0]")
    st = sol.state
    st.v[:] = np.random.default_rng(1).normal(0.0, 0.1, st.v.shape)
    p0 = (st.mass * st.v).sum(axis=1)
    scale = (st.mass * np.abs(st.v)).sum()
    for _ in range(30):
        sol.step(sol.choose_dt())
    drift = np.abs((st.mass * st.v).sum(axis=1) - p0).max()
    print(f"\nmomentum drift {drift / scale:.1e} of sum m|v|")
    assert drift <= 1e-12 * scale


def test_the_step_keeps_the_bound_of_strong_cohesion(tmp_path):
    # gamma 10: the forces' stiffness bounds the step (SurfaceTension.dt_bound, 0.38 ms
    # here) and the drop rests quietly; measured mean kinetic energy over 0.2-0.3 s: 0.58 mJ
    # at the bound, 2.9 mJ when the bound is relaxed 4x (the force bound then sets a ~1 ms
    # step and the surface rings). Asserted: the bound is what bounds the step, and it
    # halves the ringing's energy at least.
    def ringing(relax):
        sol = solver(tmp_path, 10.0, 0.0)
        sol.surface_tension.dt_bound *= relax
        ke = []

        def on_step(s):
            if s.time > 0.2:
                ke.append(0.5 * float((s.state.mass * s.state.v**2).sum()))

        sol.advance_to(0.3, on_step=on_step)
        return float(np.mean(ke)), sol.bound

    quiet, bound = ringing(1.0)
    noisy, _ = ringing(4.0)
    print(f"\nbound {bound}: mean kinetic energy {quiet * 1e3:.2f} mJ; 4x the bound: "
          f"{noisy * 1e3:.2f} mJ")
    assert bound == "tension"
    assert quiet <= 0.5 * noisy


WAX_BLOCK = """
[materials.wax]
rest_density = 1000.0
gas_constant = 1000.0
phase = "rigid"
melting_point = 310.0
solidification_point = 305.0
diffusivity = 1e-4
surface_tension = 100.0
[[objects]]
name = "block"
shape = "box"
material = "wax"
min = [0.45, 0.45, 0.15]
max = [0.51, 0.51, 0.21]
temperature = {t}
"""


@pytest.mark.parametrize("solver_name", ["dfsph", "wcsph"])
def test_the_bound_of_cohesion_holds_only_while_a_cohesive_liquid_exists(tmp_path, solver_name):
    # A wax block in mid-air with the strongest cohesion the schema allows (gamma 100:
    # SurfaceTension.dt_bound 0.085 ms, below WCSPH's sound bound of 0.13 ms) beside a
    # drop of liquid without it. Every force of the model has a liquid particle of a
    # cohesive (or adhesive) material at one end, so while the wax is solid nothing
    # bounds the step by its stiffness (before, the bound held every step of fig10's
    # first 0.1 s at full scale, with nothing melted); started above its melting point,
    # the block melts in the first step and the bound holds from then on. Asserted:
    # every step at least 1.3x the bound while the wax is solid (measured: 4.3-5.0 ms on
    # dfsph, 0.13 ms on wcsph, its sound bound); every step after the first no longer
    # than the bound once it is liquid.
    def run(temperature):
        sol = solver(tmp_path / str(temperature), 0.0, 0.0, solver=solver_name,
                     extra=WAX_BLOCK.format(t=temperature))
        sol.prime()
        dts = []
        for _ in range(20):
            dt = sol.choose_dt()
            dts.append(dt)
            sol.step(dt)
        return sol, np.array(dts)

    (tmp_path / "290.0").mkdir()
    (tmp_path / "330.0").mkdir()
    cold, dt_cold = run(290.0)
    bound = cold.surface_tension.dt_bound
    hot, dt_hot = run(330.0)
    liquid = np.count_nonzero(hot.state.phase[hot.state.object_id == 1] == 0)
    print(f"\n{solver_name}: tension bound {bound * 1e3:.2f} ms; solid wax: steps "
          f"{dt_cold.min() * 1e3:.2f}-{dt_cold.max() * 1e3:.2f} ms; melted wax ({liquid} liquid): steps after the "
          f"first {dt_hot[1:].min() * 1e3:.2f}-{dt_hot[1:].max() * 1e3:.2f} ms")
    assert np.all(cold.state.phase[cold.state.object_id == 1] != 0)
    assert dt_cold.min() > 1.3 * bound
    assert liquid > 0
    assert dt_hot[1:].max() <= bound * (1 + 1e-12)
