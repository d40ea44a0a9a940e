"""The blow-up check reads more than the motion (issue 18): a temperature, density or
strain that is not finite or leaves its bound stops the run, naming the quantity, the
particle, the frame and the step. (Temperatures reached +-3e251 K before the heat
sub-steps, and the run went on: the check read only positions, velocities and
accelerations.)
"""

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.thermal import heat
from sphpipe.sim.model import build
from sphpipe.sim.run import simulate
from sphpipe.sim.solver import BlowUp, Solver
from tiny_scene import TINY

HEATED = TINY.replace("gas_constant = 100.0", "gas_constant = 100.0\ndiffusivity = 1e-3").replace(
    "duration = 0.01", "duration = 0.05")

ELASTIC = TINY.replace("gas_constant = 100.0",
                       'gas_constant = 100.0\nphase = "elastic"\nyoungs_modulus = 1e4')


def _solver(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text, encoding="utf-8")
    model, state, bx = build(load_scene(p))
    sol = Solver(model, state, bx)
    sol.prime()
    sol.choose_dt()  # the clean state passes
    return sol


@pytest.mark.parametrize("value", [np.nan, 500.0])
def test_a_temperature_out_of_range_is_a_blow_up(tmp_path, value):
    """TINY starts at 293.15 K everywhere: the range is 293.15 K +- 1e-6 relative; 500 K
    (or NaN) in one particle is outside it."""
    sol = _solver(tmp_path, HEATED)
    lo, hi = sol.temperature_range
    assert lo < 293.15 < hi and hi - lo < 1e-3
    st = sol.state
    st.temperature[7] = value
    with pytest.raises(BlowUp, match=rf"temperature of particle {st.pid[7]} is "):
        sol.choose_dt()


def test_a_density_beyond_five_rest_densities_is_a_blow_up(tmp_path):
    sol = _solver(tmp_path, TINY)
    st = sol.state
    st.rho[3] = 5.01 * st.rest_rho[3]
    with pytest.raises(BlowUp, match=rf"density of particle {st.pid[3]} is 5010 kg/m"):
        sol.choose_dt()
    st.rho[3] = 4.99 * st.rest_rho[3]  # within the bound: no blow-up
    sol.choose_dt()


def test_a_non_finite_strain_is_a_blow_up(tmp_path):
    sol = _solver(tmp_path, ELASTIC)
    assert sol.elastic.n > 0
    sol.elastic.strain[int(sol.elastic.pids[2])] = np.inf
    with pytest.raises(BlowUp, match=rf"strain of particle {int(sol.elastic.pids[2])} is inf"):
        sol.choose_dt()


def test_the_run_names_quantity_particle_frame_and_step(tmp_path, monkeypatch):
    """A heat pass that returns NaN (a stand-in for any numerical failure of the heat
    step) during the run: the result's error names it, with frame and step, and the
    frames before it are kept."""
    p = tmp_path / "s.toml"
    p.write_text(HEATED, encoding="utf-8")
    real = heat.euler
    calls = {"n": 0}

    def broken(temperature, rate, dt):
        real(temperature, rate, dt)
        calls["n"] += 1
        if calls["n"] == 2:
            temperature[0] = np.nan

    monkeypatch.setattr(heat, "euler", broken)
    r = simulate(load_scene(p), tmp_path / "out.h5")
    assert r.error is not None
    assert "temperature of particle" in r.error and "is nan K" in r.error, r.error
    assert "blow-up while computing frame" in r.error and "at step" in r.error, r.error
    assert r.frames >= 2


def test_a_released_object_leaves_its_heat_source(tmp_path):
    """An object hanging in a heat source's box until its release_time is held at the
    source's temperature while it hangs; once released it is free, and the source no
    longer sets its temperature (it did: the source's list of held particles was made
    once, at the start). The block sits in 280 K water after its release, so it cools."""
    text = TINY.replace("gas_constant = 100.0", "gas_constant = 100.0\ndiffusivity = 1e-3") \
        .replace("duration = 0.01", "duration = 0.3").replace(
            'material = "water"\nmin = [0.0, 0.0, 0.0]\nmax = [0.15, 0.15, 0.15]\n',
            'material = "water"\nmin = [0.0, 0.0, 0.0]\nmax = [0.3, 0.3, 0.1]\n'
            'temperature = 280.0\n') + (
        '\n[[objects]]\nname = "block"\nshape = "box"\nmaterial = "water"\n'
        'min = [0.1, 0.1, 0.1]\nmax = [0.2, 0.2, 0.2]\nrelease_time = 0.05\n'
        '\n[[heat_sources]]\nname = "lamp"\nmin = [0.05, 0.05, 0.1]\nmax = [0.25, 0.25, 0.25]\n'
        'temperature = 350.0\n')
    sol = _solver(tmp_path, text)
    st = sol.state
    block = st.object_id == 1
    sol.advance_to(0.04)
    before = st.temperature[st.object_id == 1]
    sol.advance_to(0.3)
    after = st.temperature[st.object_id == 1]
    print(f"\nblock while it hangs: {before.min():.1f}..{before.max():.1f} K, after its "
          f"release: {after.min():.1f}..{after.max():.1f} K")
    assert block.any() and before.min() > 345.0  # set to 350 K at every heat pass
    assert after.min() < 340.0, "the source still pins the released block"
