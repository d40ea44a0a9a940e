"""Bending on the default path (issue 30): `auto` runs a scene with elastic bodies on
`wcsph` with explicit elasticity, whose forces carry the zero-energy-mode term
(sim/solids/implicit_elastic.ElasticEnergy, the materials' `zero_energy_control`). A
clamped cantilever four particles thick, written as a user would (no solver keys), of
a section and length no other test uses (6 x 4 spacings, 30 free; tests/test_corotated.py
has 8 x 4 x 36, tests/test_implicit_elastic.py 4 x 4 x 15), sags under its own weight.

Source: Euler-Bernoulli, tip deflection rho g A L^4 / (8 E I), I = b t^3 / 12, and the
first bending period 2 pi L^2 / (1.8751^2 sqrt(E I / (rho A))). Tolerance: 15% (the
issue's); Timoshenko's shear adds under 2% at L / t = 7.5. The bar is released straight
and swings about its rest shape with light Kelvin-Voigt damping (eta omega / (2 E) =
0.05%), so the rest deflection is the mean over whole periods.
"""

import numpy as np
import pytest

from test_corotated import whole_periods_mean
from test_elastic_sim import run

BAR = """\
name = "bar"
[simulation]
duration = 1.0
particle_spacing = {s}
gravity = [0.0, 0.0, -9.81]
[container]
min = [0.0, 0.0, 0.0]
max = [{cx}, {cy}, {cz}]
[materials.m]
rest_density = 1000.0
gas_constant = 1000.0
phase = "elastic"
youngs_modulus = 2e7
poisson_ratio = 0.3
damping = 300.0
{extra}
[[objects]]
name = "bar"
shape = "box"
material = "m"
min = [0.0, {y0}, {z0}]
max = [{x1}, {y1}, {z1}]
clamp = [[0.0, 0.0, 0.0], [{xc}, {cy}, {cz}]]
"""
WIDTH, THICKNESS, FREE = 6, 4, 30  # in spacings
YOUNG, RHO = 2e7, 1000.0


def beam(spacing):
    """Euler-Bernoulli's tip deflection (m) and first period (s) of the bar."""
    length, b, t = FREE * spacing, WIDTH * spacing, THICKNESS * spacing
    inertia = b * t**3 / 12
    sag = RHO * 9.81 * b * t * length**4 / (8 * YOUNG * inertia)
    period = 2 * np.pi * length**2 / (1.8751**2 * np.sqrt(YOUNG * inertia / (RHO * b * t)))
    return sag, period


def bending(tmp_path, spacing, extra="", periods=3.5):
    """Mean tip deflection over whole periods / Euler-Bernoulli's, and the solver."""
    from sphpipe.scene import load_scene
    from sphpipe.sim.model import build
    from sphpipe.sim.solver import Solver

    s = spacing
    path = tmp_path / f"bar_{spacing}.toml"
    path.write_text(BAR.format(s=s, extra=extra, cx=(FREE + 9) * s, cy=(WIDTH + 4) * s,
                               cz=40 * s, y0=2 * s, y1=(WIDTH + 2) * s, z0=30 * s,
                               z1=(30 + THICKNESS) * s, x1=(FREE + 3) * s, xc=3 * s),
                    encoding="utf-8")
    sol = Solver(*build(load_scene(path)))
    st = sol.state
    tip = st.pid[st.x[0] > (FREE + 2) * s]  # the last layer, 30 spacings past the clamp's
    z0 = st.x[2, np.isin(st.pid, tip)].mean()
    sag, period = beam(spacing)
    # whole periods after the first 0.05 s (``periods`` of Euler-Bernoulli's)
    series = run(sol, 0.05 + periods * period,
                 lambda q: (z0 - q.state.x[2, np.isin(q.state.pid, tip)].mean(),))
    return whole_periods_mean(series[series[:, 0] > 0.05]) / sag, sol


@pytest.mark.parametrize("spacing", [0.01, pytest.param(0.005, marks=pytest.mark.slow)])
def test_a_cantilever_bends_as_euler_bernoulli_says_on_the_default_path(tmp_path, spacing):
    ratio, sol = bending(tmp_path, spacing)
    print(f"\nspacing {spacing}: solver {sol.scheme.name}, tip / Euler-Bernoulli {ratio:.3f},"
          f" steps {sol.steps}")
    assert sol.scheme.name == "wcsph" and sol.model.elasticity == "explicit", "the default path"
    assert abs(ratio - 1.0) < 0.15


@pytest.mark.slow  # 25 s; the test above already fails without the control (1.677)
def test_without_the_zero_energy_control_the_default_path_bends_too_far(tmp_path):
    """The same bar with `zero_energy_control = 0`: the SPH strain does not see the
    bending's non-affine part and the bar sags more than 25% past Euler-Bernoulli
    (measured +65% on test_corotated's bar): the control is what makes the test above pass."""
    # a softer bar swings slower: sqrt(1.65) times Euler-Bernoulli's period
    ratio, _ = bending(tmp_path, 0.01, extra="zero_energy_control = 0.0", periods=5.0)
    print(f"\nwithout the control: tip / Euler-Bernoulli {ratio:.3f}")
    assert ratio > 1.25
