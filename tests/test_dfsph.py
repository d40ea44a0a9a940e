"""The incompressible solver (sim/solvers/dfsph.py, sim/fluid/incompressible.py, Bender &
Koschier 2015, 2017) and its neighbour list (sim/neighbours/pair_list.py): facts that do not
depend on a scene's tuning. The hydrostatic tank and the dam break against Martin &
Moyce run on both solvers in their own test files, with the density error asserted.
"""

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.kernels import wendland, wendland_gf
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

G = 9.81

BASE = """\
name = "dfsph_test"

[simulation]
solver = "dfsph"
duration = 1.0
particle_spacing = 0.02
gravity = {gravity}
dt_max = 0.01

[container]
min = [0.0, 0.0, 0.0]
max = [{size}, {size}, {size}]
open_top = false

[materials.water]
rest_density = 1000.0
gas_constant = 1000.0
viscosity = 1.0

[materials.rubber]
rest_density = 1200.0
gas_constant = 1000.0
phase = "elastic"
youngs_modulus = 2e4

[materials.stone]
rest_density = 2000.0
gas_constant = 1000.0
phase = "rigid"
"""


def solver_for(tmp_path, objects, gravity="[0.0, 0.0, -9.81]", size=0.6):
    path = tmp_path / "dfsph.toml"
    path.write_text(BASE.format(gravity=gravity, size=size) + objects, encoding="utf-8")
    model, st, bx = build(load_scene(path))
    sol = Solver(model, st, bx)
    sol.prime()
    return sol


def obj(name, material, lo, hi, velocity=(0.0, 0.0, 0.0)):
    return (f'\n[[objects]]\nname = "{name}"\nshape = "box"\nmaterial = "{material}"\n'
            f"min = {list(lo)}\nmax = {list(hi)}\nvelocity = {list(velocity)}\n")


def test_free_fall_is_semi_implicit_euler_exactly(tmp_path):
    # A blob of liquid at rest density falling freely (no wall within reach) feels no
    # pressure: its velocity field is uniform, so D rho / Dt = 0 and neither solve acts.
    # Semi-implicit Euler (v += g dt, then x += v dt) then gives the fall
    # g t^2 / 2 + g/2 sum dt_k^2 exactly: the second term is the integrator's own error,
    # asserted with the fall to 1e-12 relative (round-off over ~100 steps).
    sol = solver_for(tmp_path, obj("blob", "water", [0.2, 0.2, 0.4], [0.3, 0.3, 0.5]))
    st = sol.state
    z0 = st.x[2].mean()
    dts = []
    sol.advance_to(0.1, on_step=lambda s: dts.append(s.dt))
    t = sol.time
    want = 0.5 * G * t**2 + 0.5 * G * float(np.sum(np.square(dts)))
    assert z0 - st.x[2].mean() == pytest.approx(want, rel=1e-12)
    assert sol.scheme.last["density_iterations"] == sol.scheme.MIN_DENSITY_ITERATIONS
    assert np.abs(st.p).max() < 1e-6  # Pa: round-off of a lattice at rest density


def test_momentum_is_conserved_between_liquid_and_bodies(tmp_path):
    # Zero gravity, nothing near a wall: a liquid blob at 1 m/s hits a rigid stone and an
    # elastic rubber block at rest. Every force the step applies comes in pairs: the
    # liquid's pressure on the bodies is the reaction of theirs on it (2 P_i grad W_ij),
    # the bodies' contact pressure, viscosity and elasticity are antisymmetric, and a rigid
    # body integrates the sum of its particles' forces. Total momentum must stay what it
    # was to round-off: asserted to 1e-12 of the initial |P| over 0.1 s of impact.
    objects = (obj("blob", "water", [0.1, 0.2, 0.2], [0.22, 0.34, 0.34], velocity=(1.0, 0, 0))
               + obj("stone", "stone", [0.26, 0.2, 0.2], [0.32, 0.26, 0.26])
               + obj("rubber", "rubber", [0.26, 0.28, 0.28], [0.34, 0.36, 0.36]))
    sol = solver_for(tmp_path, objects, gravity="[0.0, 0.0, 0.0]", size=0.6)
    st = sol.state

    def momentum():
        return (st.mass * st.v).sum(axis=1)

    p0 = momentum()
    worst = 0.0

    def check(s):
        nonlocal worst
        worst = max(worst, float(np.abs(momentum() - p0).max()))

    sol.advance_to(0.1, on_step=check)
    v_stone = st.v[:, st.object_id == 1].mean(axis=1)
    print(f"\nmomentum drift {worst:.2e} of {np.abs(p0).max():.3e} kg m/s; stone now "
          f"{v_stone[0]:.3f} m/s")
    assert worst <= 1e-12 * np.abs(p0).max()
    assert v_stone[0] > 0.05  # the liquid did push the stone (not a vacuous check)


def test_neighbour_list_matches_brute_force(tmp_path):
    # Every pair closer than h is listed once per side, with the Wendland gradient
    # -gf(r) (x_i - x_j), stored in float32 (to 2e-7 relative: float32's 2^-23 rounding
    # of a float64 value); the number density is the brute-force kernel sum over
    # particles and walls (1e-12 relative, float64).
    objects = obj("water", "water", [0.0, 0.0, 0.0], [0.2, 0.16, 0.12])
    sol = solver_for(tmp_path, objects, size=0.3)
    st, nl, h = sol.state, sol.scheme.list, sol.model.h
    x = st.x.T
    bx = sol.walls.x.T
    for i in range(0, st.n, 37):
        d = x[i] - x
        r = np.sqrt((d**2).sum(1))
        want = set(np.flatnonzero((r < h) & (np.arange(st.n) != i)).tolist())
        got = nl.nbr[nl.off[i]:nl.end[i]]
        assert set(got.tolist()) == want and len(got) == len(want)
        want_g = [-wendland_gf(float(r[j]), h) * d[j] for j in got]
        scale = max(float(np.abs(g).max()) for g in want_g)  # the row's largest gradient
        for k, g in zip(range(nl.off[i], nl.end[i]), want_g):
            # float32 rounding relative to the row's scale (a pair at r -> h has a
            # gradient near 0, stored as a float32 denormal)
            assert np.allclose(nl.grad[:, k], g, rtol=2e-7, atol=2e-7 * scale)
        rb = np.sqrt(((x[i] - bx) ** 2).sum(1))
        assert nl.bend[i] - nl.boff[i] == np.count_nonzero(rb < h)
        delta = sum(wendland(float(v), h) for v in r[r < h]) + sum(
            wendland(float(v), h) for v in rb[rb < h])
        assert st.delta[i] == pytest.approx(delta, rel=1e-12)


def test_a_liquid_only_step_is_bound_by_the_flow(tmp_path):
    # No body: the step is the least of cfl s / max|v|, the force bound 0.25 sqrt(s/|a|)
    # and dt_max (integrate.stable_dt with no signal speed and, the liquid's viscosity
    # being implicit, no viscous bound), not WCSPH's cfl s / (sqrt(k) + |v|): asserted
    # equal to that least bound, named by the solver, and more than 3x WCSPH's step for
    # this k; the explicit viscous bound 0.125 s^2 / nu it no longer keeps is smaller
    sol = solver_for(tmp_path, obj("water", "water", [0.0, 0.0, 0.0], [0.3, 0.3, 0.2]))
    sol.advance_to(0.2)
    m, st = sol.model, sol.state
    dt = sol.choose_dt()
    vmax = np.sqrt((st.v**2).sum(0)).max()
    amax = np.sqrt((st.a**2).sum(0)).max()
    bounds = {"flow": m.cfl * m.spacing / vmax, "force": 0.25 * np.sqrt(m.spacing / amax),
              "dt_max": m.dt_max}
    wcsph = m.cfl * m.spacing / (np.sqrt(1000.0) + vmax)
    print(f"\ndt {dt:.3e} s, WCSPH's {wcsph:.3e} s, bounds {bounds}")
    assert sol.bound == min(bounds, key=bounds.get)
    assert dt == pytest.approx(min(bounds.values()), rel=1e-12)
    assert dt > 3.0 * wcsph
    assert dt > 0.125 * m.spacing**2 / m.nu_max


def test_frames_carry_the_solvers_figures(tmp_path):
    # docs/frames.md: each frame's attributes say which solver ran, how many steps and
    # iterations it took since the last frame, what bounded the step and the density
    # error reached; checked against the solver's own per-step figures
    import h5py

    from sphpipe.sim.run import simulate

    path = tmp_path / "frames.toml"
    path.write_text(BASE.format(gravity="[0.0, 0.0, -9.81]", size=0.3)
                    + obj("water", "water", [0.0, 0.0, 0.0], [0.12, 0.3, 0.2]), encoding="utf-8")
    # dt_max at the schema's default: with this file's 0.01 s the front meets the far wall
    # 0.28 spacings per step and the first-order density prediction underestimates the
    # compression there (measured up to 16% in that corner)
    loaded = load_scene(path, overrides=["simulation.duration=0.2", "simulation.fps=10",
                                         "simulation.dt_max=0.001"])
    result = simulate(loaded, tmp_path / "frames.h5")
    assert result.error is None
    with h5py.File(tmp_path / "frames.h5") as f:
        frames = [f["frames"][k] for k in sorted(f["frames"])]
        steps = [int(g.attrs["step"]) for g in frames]
        for g, a, b in zip(frames[1:], steps, steps[1:]):
            assert g.attrs["solver"] == "dfsph"
            assert g.attrs["steps_in_frame"] == b - a
            assert g.attrs["dt_mean"] == pytest.approx(0.1 / (b - a), rel=1e-9)
            assert g.attrs["density_iterations"] >= 2.0  # the solve's minimum
            assert g.attrs["density_iterations_max"] >= g.attrs["density_iterations"]
            # the error measured at the start of the next step exceeds the solve's predicted
            # one (a first-order prediction); at this coarse 0.02 m spacing, up to 1.2e-3
            assert 0.0 < g.attrs["density_error_mean"] <= 5 * loaded.scene.simulation.density_tolerance
            assert g.attrs["density_error_mean"] <= g.attrs["density_error_max"] <= 2e-2
            assert g.attrs["step_bound"] in ("flow", "dt_max")


CHILD = """
import sys
import h5py, numpy as np
from sphpipe.scene import load_scene
from sphpipe.sim.run import simulate
loaded = load_scene(sys.argv[1], scale=0.3, overrides=["simulation.duration=0.1"])
simulate(loaded, sys.argv[2])
"""


@pytest.mark.slow  # 140 s (two cold compiles); make test has the mixed scene's (test_resume.py)
def test_one_and_two_threads_give_the_same_frames(tmp_path):
    # Every parallel pass of DFSPH writes per particle and every reduction over
    # particles (the solves' mean error, rigid bodies' sums) runs serially, so the thread
    # count must not change a bit: fig11 (a rigid wax bunny melting in a hot pool: liquid,
    # rigid body, heat, phase change) at --scale 0.3 for 0.1 s, on 1 and on 2 Numba
    # threads, each from an empty Numba cache (cold and cached code differ in the last
    # bit, tests/test_wcsph_regression.py), every dataset of every frame equal.
    import os
    import subprocess
    import sys

    import h5py

    scene = os.path.join(os.path.dirname(__file__), "..", "scenes", "fig11_bunny_melt.toml")
    out = {}
    for threads in (1, 2):
        path = tmp_path / f"t{threads}.h5"
        env = dict(os.environ, NUMBA_NUM_THREADS=str(threads),
                   NUMBA_CACHE_DIR=str(tmp_path / f"cache{threads}"))
        subprocess.run([sys.executable, "-c", CHILD, scene, str(path)], env=env, check=True)
        out[threads] = path
    with h5py.File(out[1]) as a, h5py.File(out[2]) as b:
        assert a["frames/000003"].attrs["solver"] == "dfsph"
        keys = sorted(a["frames"])
        assert keys == sorted(b["frames"]) and len(keys) == 4
        for k in keys:
            for name, ds in a["frames"][k].items():
                if isinstance(ds, h5py.Dataset):
                    assert np.array_equal(ds[()], b["frames"][k][name][()]), (k, name)
