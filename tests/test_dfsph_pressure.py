"""The frames' `pressure` under DFSPH is the physical pressure (issue 32): a resting column
of a dense viscous liquid on the default settings (the scene a user measured) reads the
hydrostatic pressure, and the reading does not depend on the time step.

Reference: hydrostatics. At rest -grad p / rho0 + g = 0, so p(d) = rho0 g d at depth d
below the free surface (H the column's height, d = H - z).

Before this fix the frames held the constant-density solve's own P delta^2 of the frame's
last step: the divergence-free solve's share left out, and a single step's pressure, which
at the default density tolerance swings from 0.2 to 4.6 rho0 g H at this column's floor
(the Jacobi solves let the column sag for several steps and push it back in one, a cycle
of ~10 steps at dt 1 ms). Measured on this scene: the mean of the last 0.3 s of frames
read a slope of 2.03 rho0 g and 1.82 rho0 g H at the floor (single frames 0.22 to 4.49
rho0 g H). The frames now hold the pressure both solves applied, averaged over the
frame's steps (solvers/dfsph.py, incompressible.frame_pressure).
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

import h5py

from sphpipe.scene import load_scene
from sphpipe.sim.kernels import wendland_gf_c
from sphpipe.sim.model import build
from sphpipe.sim.run import simulate

G = 9.81
RHO0 = 1500.0

# the user's scene: rest density 1500 kg/m^3, 20 Pa s, a 0.12 x 0.08 x 0.25 m column in an
# open tank at 1 cm spacing (2,400 particles), the default solver (auto: dfsph), the
# default density tolerance and dt_max; 1.5 s, the last 0.3 s gauged (10 frames at 30 fps)
SCENE = """\
name = "dense_column"

[simulation]
duration = 1.5
fps = 30
particle_spacing = 0.01

[container]
min = [0.0, 0.0, 0.0]
max = [0.12, 0.08, 0.35]
open_top = true

[materials.syrup]
rest_density = 1500.0
gas_constant = 1000.0
viscosity = 20.0

[[objects]]
name = "column"
shape = "box"
material = "syrup"
min = [0.0, 0.0, 0.0]
max = [0.12, 0.08, 0.25]
"""
GAUGED = 0.3  # s at the end of the run


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Per dt_max override (None: the default), the model and the frames of the last
    GAUGED seconds as (positions, pressures), read from the frame file."""
    done = {}

    def run(dt_max=None):
        if dt_max not in done:
            path = tmp_path_factory.mktemp("column") / "column.toml"
            path.write_text(SCENE, encoding="utf-8")
            sets = [] if dt_max is None else [f"simulation.dt_max={dt_max}"]
            loaded = load_scene(path, overrides=sets)
            model = build(loaded)[0]
            out = path.with_suffix(".h5")
            simulate(loaded, str(out))
            with h5py.File(out) as f:
                fr = f["frames"]
                keys = sorted(fr)
                end = fr[keys[-1]].attrs["time"]
                frames = [(fr[k]["position"][:].astype(float), fr[k]["pressure"][:].astype(float))
                          for k in keys if fr[k].attrs["time"] >= end - GAUGED - 1e-9]
                solver = fr[keys[-1]].attrs["solver"]
            if solver != "dfsph":
                raise RuntimeError(f"auto picked {solver} for a liquid scene, not dfsph")
            done[dt_max] = model, frames
        return done[dt_max]

    return run


def interior(model, x):
    """The particles two spacings or more from the side walls (beyond the kernel's reach
    h = 2 s, so no wall enters their sums), and below the two top layers (whose support
    reaches out of the liquid)."""
    s = model.spacing
    return (np.all((x[:, :2] > model.lo[:2] + 2 * s) & (x[:, :2] < model.hi[:2] - 2 * s), axis=1)
            & (x[:, 2] < x[:, 2].max() - 2 * s))


def depth_fit(model, x, p):
    """Line through the layer means (layers one spacing thick) of the interior particles:
    (slope / (rho0 g), value at the floor / (rho0 g H), R^2 of the layer means)."""
    s = model.spacing
    z = x[:, 2]
    H = z.max() + 0.5 * s - model.lo[2]  # free surface half a spacing above the top layer
    inner = interior(model, x)
    layer = np.floor((z - model.lo[2]) / s).astype(int)
    zs, ps = [], []
    for k in np.unique(layer[inner]):
        sel = inner & (layer == k)
        zs.append(z[sel].mean())
        ps.append(p[sel].mean())
    zs, ps = np.array(zs), np.array(ps)
    slope, at_floor = np.polyfit(zs, ps, 1)
    r2 = 1.0 - (ps - (slope * zs + at_floor)).var() / ps.var()
    return -slope / (RHO0 * G), at_floor / (RHO0 * G * H), r2


def mean_fit(model, frames):
    x = np.mean([f[0] for f in frames], axis=0)
    p = np.mean([f[1] for f in frames], axis=0)
    return depth_fit(model, x, p)


def test_resting_column_reads_hydrostatic_pressure(runs):
    # p(d) = rho0 g d (hydrostatics), on the mean of the last 0.3 s of frames. Tolerance
    # 15%: measured +9.4% on the slope and +8.2% at the floor, and the same (+9.0%, +8.3%)
    # with the solve converged (density_tolerance 1e-5), so the offset is not the solve's
    # but SPH's: the pressure whose discrete gradient holds the column up (the next test:
    # it does, to 1%) is not rho0 g d, because the gradient of a linear field through the
    # pair force is 0.943 of the true one on the settled particles (measured; 0.950 on the
    # cubic lattice), and the symmetric form's 2 P_i sum_j grad W_ij adds 2% (measured).
    # WCSPH's p = k (rho - rho0) reads +4.5% on this scene. 15% leaves 6% over the offset
    # for the sag cycle left in a 10-frame mean (single frames: 0.95 to 1.18 at the floor).
    model, frames = runs()
    slope, floor, r2 = mean_fit(model, frames)
    print(f"\nslope {slope:.3f} rho0 g, floor {floor:.3f} rho0 g H, R^2 {r2:.4f}")
    assert slope == pytest.approx(1.0, rel=0.15)
    assert floor == pytest.approx(1.0, rel=0.15)
    assert r2 > 0.97  # linear in depth, not just right on average (measured 0.99)


def test_frame_pressure_holds_the_column_up(runs):
    # Hydrostatic equilibrium through the solver's own pressure force: the frames' pressure
    # put into the pair force m_i a_i = -sum_j (P_i + P_j) grad W_ij (P = p / delta^2,
    # incompressible.py) must give the interior particles the acceleration +g that holds
    # them against gravity, on the average over them and over the frames: this is what
    # makes the frames' value the pressure the fluid felt, not a solver factor. Interior:
    # no wall within h, so the pair sum is the whole force. delta is taken as 1 / v0 (the
    # solve holds v0 delta within the density tolerance, 5e-4: that much error in P).
    # Tolerance 3%: measured 1.007 g over the 10 frames (0.989 g on the last alone); the
    # frames before this fix gave 1.80 g (the density solve's pressure of one step).
    model, frames = runs()
    v0, h = model.v0, model.h
    mass = RHO0 * v0
    acc = []
    for x, p in frames:
        inner = interior(model, x) & (x[:, 2] > model.lo[2] + 2 * model.spacing)
        pairs = cKDTree(x).query_pairs(h, output_type="ndarray")
        i = np.concatenate([pairs[:, 0], pairs[:, 1]])  # each pair from both sides
        j = np.concatenate([pairs[:, 1], pairs[:, 0]])
        d = x[i] - x[j]
        # the Wendland gradient factor -(dW/dr) / r of kernels.wendland_gf (all r < h here)
        gf = wendland_gf_c(h) * (1.0 - np.linalg.norm(d, axis=1) / h) ** 3
        # grad_i W_ij = -gf (x_i - x_j), so m_i a_i = sum_j (P_i + P_j) gf (x_i - x_j)
        fz = np.zeros(len(x))
        np.add.at(fz, i, (p[i] + p[j]) * v0 * v0 * gf * d[:, 2])
        acc.append((fz / mass)[inner].mean())
    a = float(np.mean(acc))
    print(f"\npressure acceleration of the interior {a:.3f} m/s^2 ({a / G:.3f} g)")
    assert a == pytest.approx(G, rel=0.03)


def test_pressure_does_not_depend_on_dt(runs):
    # The same column at dt_max halved (0.5 ms: every step halves, the flow bound is far
    # above). Before this fix the frame's last step, shortened to land on the frame time,
    # set the pressure written. The fits of the two runs' frame means agree within 3%:
    # measured 1.093 and 1.088 rho0 g on the slope (0.5%), 1.082 and 1.081 rho0 g H at
    # the floor (0.1%); before this fix 2.03 and 1.97 (3%), 1.82 and 1.91 (5%).
    model, frames = runs()
    half_model, half = runs(5e-4)
    slope, floor, _ = mean_fit(model, frames)
    half_slope, half_floor, _ = mean_fit(half_model, half)
    print(f"\ndt_max 1 ms: {slope:.3f}, {floor:.3f}; 0.5 ms: {half_slope:.3f}, {half_floor:.3f}")
    assert half_slope == pytest.approx(slope, rel=0.03)
    assert half_floor == pytest.approx(floor, rel=0.03)
