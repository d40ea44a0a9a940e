"""Nozzle emitters (sim/fluid/emitter.py; Solenthaler 2007, Figs. 12-13 pour hot liquid in).

Facts asserted:
- counts: a disc of radius 2 s holds the 13 lattice sites with i^2 + j^2 <= 4, and by
  time t exactly 13 (floor((t - start) |v| / s) + 1) particles have left;
- a jet without gravity or viscosity is a lattice below rest density (p = 0): every
  particle keeps the jet velocity and sits at site + v (t - t_k) (Newton's first law,
  to round-off); with gravity and no viscosity its front layer falls ballistically,
  z = z0 + v_z tau - g tau^2 / 2 (kick-drift-kick is exact for a constant force);
- waiting particles are out of the simulation: until the first layer is due, a pool
  evolves bit for bit as in the same scene without the emitter, and the emitted liquid
  leaves at the emitter's temperature although the surface cools;
- frames mark waiting particles with phase 4 at their outlet, and surfaces leave them out.
"""

import math

import h5py
import numpy as np
import pytest

from sphpipe.io.frames import PHASE_WAITING
from sphpipe.scene import SceneError, load_scene
from sphpipe.sim.fluid.emitter import outlet_sites
from sphpipe.sim.model import build
from sphpipe.sim.run import simulate
from sphpipe.sim.solver import Solver
from sphpipe.surface.run import reconstruct_file

S = 0.01

SCENE = """\
name = "nozzle"

[simulation]
duration = {duration}
fps = 30
particle_spacing = 0.01
gravity = [0.0, 0.0, {g}]
artificial_viscosity = {alpha}

[container]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.2, 0.4]

[materials.water]
rest_density = 1000.0
gas_constant = 400.0
viscosity = {mu}
diffusivity = 1e-4

[heat]
surface_cooling = {cooling}
ambient_temperature = 280.0

[[objects]]
name = "pool"
shape = "box"
material = "water"
min = [0.0, 0.0, 0.0]
max = [0.2, 0.2, 0.04]
temperature = 300.0

{emitter}"""

EMITTER = dict(name='"tap"', material='"water"', center="[0.1, 0.1, 0.3]", radius="0.02",
               velocity="[0.0, 0.0, -1.0]", start="0.0", stop="0.2", temperature="350.0")
WAX = """
[materials.wax]
rest_density = 900.0
gas_constant = 400.0
phase = "elastic"
youngs_modulus = 1e5
melting_point = 320.0
"""


def scene(tmp_path, fname="nozzle.toml", duration=0.2, g=-9.81, alpha=0.1, mu=0.01,
          cooling=0.0, emitter=True, **fields):
    """The pool scene; ``fields`` replace the emitter's keys (TOML text)."""
    em = ""
    if emitter:
        em = "[[emitters]]\n" + "".join(f"{k} = {v}\n" for k, v in
                                          dict(EMITTER, **fields).items())
    text = SCENE.format(duration=duration, g=g, alpha=alpha, mu=mu, cooling=cooling,
                        emitter=em) + WAX
    path = tmp_path / fname
    path.write_text(text, encoding="utf-8")
    return path


def test_outlet_disc_holds_the_lattice_sites_of_the_disc():
    sites = outlet_sites((0.1, 0.1, 0.3), 2 * S, (0.0, 0.0, -1.0), S)
    assert sites.shape == (3, 13)  # i^2 + j^2 <= 4: 1 + 4 + 4 + 4
    assert np.allclose(sites[2], 0.3, atol=1e-15)  # across the jet
    # an oblique jet: the disc is perpendicular to it, its sites one spacing apart
    v = np.array([1.0, 2.0, -2.0])
    sites = outlet_sites((0.1, 0.1, 0.3), 2 * S, v, S)
    assert np.allclose((sites - sites.mean(axis=1, keepdims=True)).T @ v, 0.0, atol=1e-15)
    d = np.linalg.norm(sites[:, :, None] - sites[:, None, :], axis=0)
    assert d[d > 0].min() == pytest.approx(S, rel=1e-12)
    assert outlet_sites((0.1, 0.1, 0.3), 0.3 * S, v, S).shape == (3, 1)


def test_layers_leave_on_time_and_waiting_ones_are_marked_in_the_frames(tmp_path):
    out = tmp_path / "run.h5"
    simulate(load_scene(scene(tmp_path, duration=0.1, stop="0.05")), out)
    total = 13 * 6  # layers at 0, 0.01, ..., 0.05 s
    with h5py.File(out) as f:
        assert len(f["particles/mass"]) == 20 * 20 * 4 + total  # the pool and the jet
        oid = f["frames/000000/object_id"][()]
        assert (oid == 1).sum() == total
        for k in range(4):
            g = f[f"frames/{k:06d}"]
            t = g.attrs["time"]
            ph = g["phase"][()]
            left = 0 if k == 0 else 13 * min(math.floor(t / 0.01 + 1e-9) + 1, 6)
            assert (ph == PHASE_WAITING).sum() == total - left
            assert np.all(oid[ph == PHASE_WAITING] == 1)
            # waiting particles sit on the outlet disc
            xw = g["position"][()][ph == PHASE_WAITING]
            assert np.allclose(xw[:, 2], 0.3, atol=1e-6)
            assert np.all(np.hypot(xw[:, 0] - 0.1, xw[:, 1] - 0.1) <= 0.02 + 1e-6)


def test_a_jet_in_zero_gravity_keeps_its_velocity(tmp_path):
    model, st, bx = build(load_scene(scene(tmp_path, g=0.0, alpha=0.0, mu=0.0, stop="0.1")))
    sol = Solver(model, st, bx)
    sol.advance_to(0.1)
    em = model.emitters
    out = st.pid >= em.first
    k = st.pid[out] - em.first
    left = em.time[k] <= 0.1 - 1e-12  # the layer at exactly t = 0.1 leaves next step
    assert left.sum() == 13 * 10
    want = em.site[:, k[left]] + em.velocity[:, k[left]] * (sol.time - em.time[k[left]])
    err = np.abs(st.x[:, out][:, left] - want).max()
    print(f"\nzero-gravity jet: largest deviation from x = site + v (t - t_k): {err:.2e} m")
    assert err < 1e-12
    # round-off: the densest jet particles sit at rest density to ~1e-16 relative, so
    # their clamped pressure is round-off, not exactly 0
    assert np.abs(st.v[:, out][:, left] - em.velocity[:, k[left]]).max() < 1e-9


def test_the_front_of_a_falling_jet_is_ballistic(tmp_path):
    # kick-drift-kick is exact for a constant acceleration: WCSPH's integrator (DFSPH's
    # semi-implicit Euler is off by g/2 sum dt^2, tests/test_dfsph.py)
    model, st, bx = build(load_scene(scene(tmp_path, alpha=0.0, mu=0.0, stop="0.04"),
                                     overrides=['simulation.solver="wcsph"']))
    sol = Solver(model, st, bx)
    sol.advance_to(0.1)
    front = (st.pid >= model.emitters.first) & (st.pid < model.emitters.first + 13)
    tau = sol.time
    want = 0.3 - 1.0 * tau - 0.5 * 9.81 * tau**2
    z = st.x[2, front]
    print(f"\nfront layer after {tau:.3f} s: z = {z.mean():.6f} m, ballistic {want:.6f} m")
    assert np.abs(z - want).max() < 1e-9


def test_waiting_particles_do_not_touch_the_scene(tmp_path):
    # surface cooling on: the pool's surface cools, the waiting liquid must not
    runs = {}
    for with_emitter in (True, False):
        model, st, bx = build(load_scene(scene(
            tmp_path, fname=f"w{with_emitter}.toml", cooling=5.0, start="0.1", stop="0.15",
            emitter=with_emitter)))
        sol = Solver(model, st, bx)
        # (the time step allows for the jet speed from dt_max before the first layer)
        sol.advance_to(0.09)
        pool = st.object_id == 0
        order = np.argsort(st.pid[pool])
        runs[with_emitter] = (st.x[:, pool][:, order], st.temperature[pool][order], sol.steps)
        if with_emitter:
            t_wait = st.temperature[st.object_id == 1]
            sol.advance_to(0.125)
            left = (st.object_id == 1) & ~st.waiting
            assert left.sum() == 13 * 3
    dx = np.abs(runs[True][0] - runs[False][0]).max()
    dT = np.abs(runs[True][1] - runs[False][1]).max()
    print(f"\npool with and without a waiting emitter after 0.09 s: |dx| <= {dx:.1e} m, "
          f"|dT| <= {dT:.1e} K, steps {runs[True][2]} and {runs[False][2]}")
    assert runs[True][2] == runs[False][2]
    assert dx == 0.0 and dT == 0.0
    assert runs[True][1].min() < 299.0  # the pool's surface did cool
    assert np.all(t_wait == 350.0)


def test_surfaces_leave_waiting_particles_out(tmp_path):
    out = tmp_path / "run.h5"
    simulate(load_scene(scene(tmp_path, duration=1 / 30, start="0.5", stop="0.6")), out)
    res = reconstruct_file(out, tmp_path / "meshes", frames="0")
    import meshio
    mesh = meshio.read(tmp_path / "meshes" / res["files"][0])
    top = mesh.points[:, 2].max()
    print(f"\nsurface of frame 0 reaches z = {top:.4f} m; the outlet is at 0.3 m")
    assert top < 0.1  # the pool only (0.04 m deep), no blob at the outlet


@pytest.mark.parametrize("field, value", [
    ("velocity", "[0.0, 0.0, 0.0]"),
    ("temperature", "300.0"),  # below wax's melting point: it would leave frozen
    ("center", "[0.1, 0.1, 0.5]"),
    ("name", '"pool"'),
    ("stop", "0.0"),
    ("material", '"lava"'),
])
def test_bad_emitters_are_reported_by_key(tmp_path, field, value):
    fields = {field: value}
    if field == "temperature":
        fields["material"] = '"wax"'
    with pytest.raises(SceneError, match=rf"emitters\[0\]\.{field}"):
        load_scene(scene(tmp_path, **fields))
