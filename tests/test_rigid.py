"""Rigid bodies (sim/solids/rigid.py, Solenthaler 2007 §Rigid Bodies after Baraff 1997) inside
the full solver step: what the rigid-body issue asks to be shown.

Coarse scenes (spacing 1 cm) keep each run to seconds. Sources and tolerances per test;
run with -s to see the measured numbers.
"""

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import PHASE_RIGID, build
from sphpipe.sim.solver import Solver

S = 0.01

BASE = """\
name = "rigid_test"

[simulation]
duration = 1.0
fps = 10
particle_spacing = 0.01
gravity = {gravity}

[container]
min = [0.0, 0.0, 0.0]
max = [{size}, {size}, {height}]
open_top = false
wall_friction = {wall_friction}

[materials.water]
rest_density = 1000.0
gas_constant = {k}

[materials.stone]
rest_density = {density}
gas_constant = {k}
viscosity = {viscosity}
phase = "rigid"

[materials.jelly]
rest_density = 1000.0
gas_constant = {k}
phase = "elastic"
youngs_modulus = 2e5
poisson_ratio = 0.3
damping = 20.0
"""


def box(name, lo, hi, material="stone", extra=""):
    return (f'\n[[objects]]\nname = "{name}"\nshape = "box"\nmaterial = "{material}"\n'
            f"min = {[float(v) for v in lo]}\nmax = {[float(v) for v in hi]}\n{extra}")


def solver(tmp_path, objects, gravity="[0.0, 0.0, -9.81]", size=0.3, height=0.3, k=1000.0,
           density=1000.0, viscosity=0.0, wall_friction=0.0):
    text = BASE.format(gravity=gravity, size=size, height=height, k=k, density=density,
                       viscosity=viscosity, wall_friction=wall_friction)
    text += "".join(objects)
    path = tmp_path / f"scene_{abs(hash(text))}.toml"
    path.write_text(text, encoding="utf-8")
    model, st, bx = build(load_scene(path))
    sol = Solver(model, st, bx)
    sol.prime()
    return sol


def by_pid(st, name):
    out = np.empty_like(getattr(st, name))
    if out.ndim == 2:
        out[:, st.pid] = getattr(st, name)
    else:
        out[st.pid] = getattr(st, name)
    return out


def pair_distances(x):
    return np.sqrt(((x.T[:, None, :] - x.T[None, :, :]) ** 2).sum(-1))


def test_free_fall_follows_g_t2_over_2(tmp_path):
    """A rigid cube dropped from rest falls z0 - g t^2 / 2 until it nears the floor:
    measured at t = 0.15 s, 11 cm above it. The body's kick-drift-kick step is exact for a
    constant force, so only round-off remains: 1e-9 relative asserted (it was 1%, issue 18;
    docs/physics.md says "to print precision")."""
    sol = solver(tmp_path, [box("cube", [0.12, 0.12, 0.18], [0.18, 0.18, 0.24])])
    rb = sol.rigid
    assert rb.count == 1 and np.all(sol.state.phase == PHASE_RIGID)
    z0 = rb.com[2, 0]
    sol.advance_to(0.15)
    drop = z0 - rb.com[2, 0]
    want = 0.5 * 9.81 * 0.15**2
    print(f"\nfall in 0.15 s: {drop * 1e3:.4f} mm, g t^2/2 = {want * 1e3:.4f} mm")
    assert abs(drop / want - 1.0) < 1e-9


@pytest.mark.parametrize("shape", [(6, 6, 6), (9, 5, 3)], ids=["cube", "asymmetric"])
def test_a_spinning_body_keeps_L_and_energy_and_its_shape(tmp_path, shape):
    """Zero gravity, no contact, 1,000 steps of a body spun about a skew axis: angular
    momentum (recomputed from the particles' positions and velocities), kinetic energy
    and every pairwise distance. Measured 4.7e-16 / 9.8e-9 / 3.6e-15 relative at worst;
    asserted 1e-13 / 1e-7 / 1e-13 (they were 1e-6 / 1% / 1e-9, issue 18). The 9 x 5 x 3
    box has three distinct principal moments, so it tumbles."""
    lo = np.array([0.15, 0.15, 0.15]) - 0.5 * S * np.array(shape)
    hi = lo + S * np.array(shape)
    sol = solver(tmp_path, [box("body", lo.round(6), hi.round(6),
                                extra="angular_velocity = [3.0, 7.0, 11.0]\n")],
                 gravity="[0.0, 0.0, 0.0]")
    st, rb = sol.state, sol.rigid
    spin = rb.inertia_body[:, :, 0]
    moments = np.linalg.eigvalsh(spin)
    def momentum():
        x, v, m = by_pid(st, "x"), by_pid(st, "v"), by_pid(st, "mass")
        com = (m * x).sum(axis=1) / m.sum()
        return np.cross((x - com[:, None]).T, (m * v).T).sum(axis=0)

    l0 = momentum()
    e0 = rb.kinetic_energy()[0]
    d0 = pair_distances(by_pid(st, "x"))
    worst = 0.0
    for _ in range(1000):
        sol.step(sol.choose_dt())
        worst = max(worst, abs(rb.kinetic_energy()[0] / e0 - 1.0))
    dl = np.abs(momentum() - l0).max() / np.linalg.norm(l0)
    d1 = pair_distances(by_pid(st, "x"))
    off = d0 > 0
    dd = np.abs(d1[off] / d0[off] - 1.0).max()
    turned = np.degrees(2 * np.arccos(min(1.0, abs(rb.quat[0, 0]))))
    print(f"\nmoments {np.round(moments / moments.max(), 3)}; turned {turned:.0f} deg in "
          f"{sol.time * 1e3:.0f} ms; |dL|/|L| {dl:.1e}, energy within {worst:.1e}, "
          f"distances within {dd:.1e}")
    assert turned > 30.0
    assert dl < 1e-13
    assert worst < 1e-7
    assert dd < 1e-13


def test_buoyancy_floats_sinks_and_hovers(tmp_path):
    """A 6 S cube in water 10 S deep (issue, Archimedes): density 500 floats with 50% +-
    10% of its height below the surface at rest (mean over the last 0.3 s of 1 s), 2000
    sinks to the floor within it, 1000 neither rises nor sinks (its centre moves less than
    1.5 S).
    The cube starts half under, in a hole in the water; k = 400 keeps the water within
    0.3% of its rest density (rho g H / k) and the step long."""
    results = {}
    for density in (500.0, 2000.0, 1000.0):
        under = {500.0: 0.03, 2000.0: 0.03, 1000.0: 0.08}[density]
        lo = [0.045, 0.045, round(0.10 - under, 4)]
        hi = [0.105, 0.105, round(0.16 - under, 4)]
        sol = solver(tmp_path, [box("cube", lo, hi),
                                box("pool", [0.0, 0.0, 0.0], [0.15, 0.15, 0.10], "water")],
                     size=0.15, height=0.2, k=400.0, density=density)
        st, rb = sol.state, sol.rigid
        c0 = rb.com[2, 0]
        fluid = st.rigid_id < 0
        frac = []
        while sol.time < 1.0:
            sol.step(sol.choose_dt())
            if density == 2000.0 and st.x[2, ~fluid].min() < 1.5 * S:
                break  # on the floor within the second: what is asserted of it
            if sol.time > 0.7:
                fluid = st.rigid_id < 0
                xy = st.x[:2]
                away = (np.abs(xy[0] - rb.com[0, 0]) > 0.05) | (np.abs(xy[1] - rb.com[1, 0]) > 0.05)
                surface = st.x[2, fluid & away].max() + 0.5 * S
                bottom = st.x[2, ~fluid].min() - 0.5 * S
                frac.append((surface - bottom) / (6 * S))
        results[density] = (float(np.mean(frac)), rb.com[2, 0] - c0, st.x[2, ~fluid].min())
    f500, _, _ = results[500.0]
    _, _, low2000 = results[2000.0]
    _, moved1000, _ = results[1000.0]
    print(f"\ndensity 500: {f500 * 100:.1f}% under; 2000: lowest particle {low2000 / S:.2f} S "
          f"above the floor; 1000: centre moved {moved1000 / S:+.2f} S")
    assert abs(f500 - 0.5) < 0.1
    assert low2000 < 1.5 * S  # no whole layer of water left under it (that would be 1.5 S)
    assert abs(moved1000) < 1.5 * S


def test_boxes_dropped_on_the_floor_and_on_each_other_come_to_rest(tmp_path):
    """Two rigid boxes fall, the upper one onto the lower, the lower onto the floor
    (issue): they come to rest (speeds under 2 cm/s at 0.8 s) and never penetrate: the
    closest particles of the two stay more than S/2 apart and the lowest particle stays
    above z = 0, half a spacing from the wall's first layer. Pressure contact is a spring:
    without dissipation the boxes still bounced at 1.1 m/s after 0.8 s (measured). The
    rigid material's viscosity (100 Pa s) acts only at contacts, since pairs inside one
    body are skipped, and wall_friction = 1 lets it act against the floor too."""
    sol = solver(tmp_path, [box("low", [0.1, 0.1, 0.02], [0.18, 0.16, 0.08]),
                            box("high", [0.11, 0.11, 0.12], [0.17, 0.17, 0.16])],
                 viscosity=100.0, wall_friction=1.0)
    st, rb = sol.state, sol.rigid
    closest, lowest = np.inf, np.inf
    while sol.time < 0.8:
        sol.step(sol.choose_dt())
        if sol.steps % 10 == 0:
            a, b = st.x[:, st.rigid_id == 0], st.x[:, st.rigid_id == 1]
            closest = min(closest, np.sqrt(((a.T[:, None] - b.T[None]) ** 2).sum(-1)).min())
            lowest = min(lowest, st.x[2].min())
    speed = np.abs(st.v).max()
    print(f"\nclosest {closest / S:.2f} S, lowest particle {lowest / S:.2f} S above the floor, "
          f"fastest particle at the end {speed * 100:.2f} cm/s")
    assert closest > 0.5 * S
    assert lowest > 0.0
    assert speed < 0.02
    assert sorted(set(st.body_id.tolist())) == [0, 1]


def test_a_mixed_object_has_a_rigid_core_and_a_deforming_shell(tmp_path):
    """A rigid core bonded inside an elastic shell (bonded_to: one body) is dropped on the
    floor: the core's pairwise distances stay constant (2.9e-15 relative measured, 1e-13
    asserted; it was 1e-9) while the shell deforms (von Mises strain above 1e-3
    somewhere), and it stays one body."""
    core = box("core", [0.13, 0.13, 0.13], [0.17, 0.17, 0.17])
    shell = box("shell", [0.11, 0.11, 0.11], [0.19, 0.19, 0.19], "jelly",
                'bonded_to = ["core"]\n')
    sol = solver(tmp_path, [core, shell])
    st, el = sol.state, sol.elastic
    assert sol.rigid.count == 1 and len(set(st.body_id.tolist())) == 1
    core_pids = np.sort(st.pid[st.rigid_id == 0])
    d0 = pair_distances(by_pid(st, "x")[:, core_pids])
    peak, lowest = 0.0, np.inf
    while sol.time < 0.25:
        sol.step(sol.choose_dt())
        peak = max(peak, el.strain.max())
        lowest = min(lowest, st.x[2].min())
    d1 = pair_distances(by_pid(st, "x")[:, core_pids])
    off = d0 > 0
    dd = np.abs(d1[off] / d0[off] - 1.0).max()
    print(f"\ncore distances within {dd:.1e}; shell strain up to {peak:.4f}; lowest "
          f"{lowest / S:.2f} S")
    assert lowest < 0.02, "it must have landed"
    assert dd < 1e-13
    assert peak > 1e-3
    assert len(set(st.body_id.tolist())) == 1


def test_momentum_of_fluid_and_bodies_is_conserved(tmp_path):
    """Closed box, no gravity: a rigid box flies into a resting blob of water and through
    it, touching no wall. Pair forces are antisymmetric and a body's force is the sum of
    its particles', so total linear momentum is conserved over 1,000 steps to round-off:
    4.6e-15 relative measured, 1e-12 asserted (it was 1e-6, issue 18)."""
    sol = solver(tmp_path, [box("bullet", [0.05, 0.12, 0.12], [0.09, 0.18, 0.18],
                                extra="velocity = [1.0, 0.0, 0.0]\n"),
                            box("blob", [0.12, 0.1, 0.1], [0.2, 0.2, 0.2], "water")],
                 gravity="[0.0, 0.0, 0.0]")
    st, rb = sol.state, sol.rigid
    p0 = (st.mass * st.v).sum(axis=1)
    worst = 0.0
    for _ in range(1000):
        sol.step(sol.choose_dt())
        p = (st.mass * st.v).sum(axis=1)
        worst = max(worst, np.abs(p - p0).max() / np.linalg.norm(p0))
    fluid_p = (st.mass * st.v)[:, st.rigid_id < 0].sum(axis=1)
    print(f"\n{sol.time * 1e3:.0f} ms: fluid took {fluid_p[0] / p0[0] * 100:.1f}% of the "
          f"momentum; total conserved to {worst:.1e}")
    assert fluid_p[0] > 0.05 * p0[0], "the body must have hit the water"
    assert worst < 1e-12


def test_a_kinematic_block_follows_its_path_and_pushes_water(tmp_path):
    """A rigid block with a path moves exactly as keyed (linear between keys) whatever
    pushes it, and pushes the water in front of it."""
    paddle = box("paddle", [0.03, 0.02, 0.01], [0.05, 0.28, 0.1],
                 extra="path = [[0.0, 0.0, 0.0, 0.0], [0.2, 0.1, 0.0, 0.0]]\n")
    sol = solver(tmp_path, [paddle, box("water", [0.06, 0.0, 0.0], [0.3, 0.3, 0.08], "water")],
                 k=400.0)
    st, rb = sol.state, sol.rigid
    x0 = by_pid(st, "x")[:, by_pid(st, "rigid_id") == 0]
    sol.advance_to(0.1)
    x1 = by_pid(st, "x")[:, by_pid(st, "rigid_id") == 0]
    shift = x1 - x0
    fluid_px = (st.mass * st.v)[0, st.rigid_id < 0].sum()
    print(f"\npaddle moved {shift[0].mean() * 1e3:.3f} mm (50 expected); water momentum "
          f"{fluid_px:.3g} kg m/s")
    assert np.allclose(shift[0], 0.05, atol=1e-12) and np.allclose(shift[1:], 0.0, atol=1e-12)
    assert fluid_px > 0.0


def test_frames_carry_the_bodies(tmp_path):
    """simulate writes /frames/N/bodies: per rigid body its centre of mass (the mass-
    weighted mean of its particles in the same frame, to float32 precision), a unit
    quaternion, the body_id of its particles, and the velocity of free fall."""
    from sphpipe.io.frames import open_frames, read_frame
    from sphpipe.sim.run import simulate

    text = BASE.format(gravity="[0.0, 0.0, -9.81]", size=0.3, height=0.3, k=1000.0,
                       density=1000.0, viscosity=0.0, wall_friction=0.0)
    text = text.replace("duration = 1.0", "duration = 0.1")
    text += box("a", [0.05, 0.05, 0.15], [0.09, 0.09, 0.19]) + box(
        "b", [0.15, 0.15, 0.15], [0.2, 0.2, 0.2], extra="angular_velocity = [0.0, 0.0, 5.0]\n")
    path = tmp_path / "bodies.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "run.h5"
    simulate(load_scene(path), out)
    with open_frames(out) as f:
        mass = f["particles/mass"][()]
        fr = read_frame(f, 1)
    b = fr["bodies"]
    assert len(b["mass"]) == 2
    for k in range(2):
        members = fr["body_id"] == b["body_id"][k]
        com = (mass[members, None] * fr["position"][members]).sum(0) / mass[members].sum()
        assert np.allclose(com, b["center_of_mass"][k], atol=1e-6)
        assert b["mass"][k] == pytest.approx(mass[members].sum(), rel=1e-12)
    assert np.allclose(np.linalg.norm(b["orientation"], axis=1), 1.0, atol=1e-12)
    assert np.allclose(b["velocity"][:, 2], -9.81 * fr["time"], rtol=1e-9)
    assert b["angular_velocity"][1, 2] == pytest.approx(5.0, rel=1e-9)
