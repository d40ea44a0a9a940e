"""Dam break against Martin & Moyce (1952), the standard SPH validation case.

Reference data: J. C. Martin, W. J. Moyce, "An experimental study of the collapse of
liquid columns on a rigid horizontal plane", Phil. Trans. R. Soc. A 244 (1952) 312-324,
Table 2, column n^2 = 2 (height 2a), a = 2.25 in: surge front Z = x/a against
T = t sqrt(2 g / a). Tolerance: 15% (issue) over T <= 2.5. The scene is the same
geometry with a = 0.1458 m; run at --scale 0.5 (4,563 particles).
"""

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

A = 0.1458
G = 9.81
MM_T = [0.41, 0.84, 1.19, 1.43, 1.63, 1.83, 1.98, 2.20, 2.32, 2.51]
MM_Z = [1.11, 1.22, 1.44, 1.67, 1.89, 2.11, 2.33, 2.56, 2.78, 3.00]


@pytest.fixture(scope="module", params=["wcsph", "dfsph"])
def front(request):
    loaded = load_scene("scenes/dam_break.toml", scale=0.5,
                        overrides=[f'simulation.solver="{request.param}"'])
    model, state, walls = build(loaded)
    solver = Solver(model, state, walls)
    m0 = state.mass.sum()
    out = []
    comp = []

    def density_error(sv):
        comp.append((sv.scheme.last["compression_mean"], sv.scheme.last["compression_max"]))

    for T in MM_T:
        solver.advance_to(T / np.sqrt(2 * G / A),
                          on_step=density_error if request.param == "dfsph" else None)
        # the front is the foremost particle's surface, half a spacing ahead of it
        out.append((state.x[0].max() + 0.5 * model.spacing) / A)
    return np.array(out), m0, state.mass.sum(), np.array(comp).reshape(-1, 2)


def test_front_follows_martin_moyce(front):
    z, _, _, _ = front
    err = (z - np.array(MM_Z)) / np.array(MM_Z)
    assert np.all(np.abs(err) < 0.15), np.round(err, 3)


def test_front_advances_monotonically(front):
    z, _, _, _ = front
    assert np.all(np.diff(z) > 0)


def test_mass_is_constant(front):
    _, m0, m1, _ = front
    assert m1 == m0


def test_incompressible_density_error(front, request):
    # issue 12: DFSPH keeps the density error (max(rho/rho0 - 1, 0) over the liquid at
    # the start of every step) at mean <= 0.1% and max <= 1% through the collapse
    _, _, _, comp = front
    if not len(comp):
        pytest.skip("WCSPH compresses by design")
    print(f"density error: mean {comp[:, 0].mean():.2e} (worst step {comp[:, 0].max():.2e}), "
          f"max {comp[:, 1].max():.2e}")
    assert comp[:, 0].max() <= 1e-3
    assert comp[:, 1].max() <= 1e-2
