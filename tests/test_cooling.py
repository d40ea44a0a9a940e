"""The air's cooling of the free surface (sim/thermal/cooling.py, an effect of its own): each
heat sub-step adds -lambda w_i (T_i - T_amb) to dT/dt, w_i the particle's share of a free
surface, and the heat pass integrates it with explicit Euler within 0.5 / lambda."""

import numpy as np
import pytest

from test_heat import S, held_block, heat_step

LAMBDA, T0, T_AMB = 5.0, 300.0, 280.0


def test_a_free_face_relaxes_as_explicit_euler_of_newtons_law(tmp_path):
    """No diffusion (c = 0): a particle on the middle of a free face is a whole surface
    (w = 1), so n passes of dt give T_amb + (T0 - T_amb) (1 - lambda dt)^n (Newton's law
    of cooling under explicit Euler), to 1e-12 K; a particle three spacings inside
    (w = 0) keeps T0 exactly; no particle cools faster than a whole surface."""
    sol = held_block(tmp_path, 8, c=0.0, cooling=LAMBDA)
    st = sol.state
    assert sol.cooling.heat_interval() == pytest.approx(0.5 / LAMBDA)
    dt, n = 2e-3, 50
    for k in range(n):  # forced: a pass each (unforced they gather up to 0.5 / lambda)
        heat_step(sol, dt, (k + 1) * dt, force=True)
    x = st.x
    centre = 0.01 + 4 * S
    top = (np.abs(x[0] - centre) < S) & (np.abs(x[1] - centre) < S) & (x[2] > 0.01 + 7 * S)
    depth = np.min(np.minimum(x - 0.01, 0.09 - x), axis=0) / S
    inside = depth > 3.0
    expected = T_AMB + (T0 - T_AMB) * (1.0 - LAMBDA * dt) ** n
    print(f"\ntop face {st.temperature[top]} K, expected {expected:.6f} K")
    assert top.sum() >= 1 and inside.sum() >= 1
    assert np.abs(st.temperature[top] - expected).max() < 1e-12
    assert np.all(st.temperature[inside] == T0)
    assert st.temperature.min() >= expected - 1e-12


def test_the_heat_pass_keeps_its_sub_steps_within_the_cooling_bound(tmp_path):
    """A flow step longer than 0.5 / lambda is split into equal heat sub-steps within it
    (here 1 s of pending time at lambda = 5 /s: 10 sub-steps of 0.1 s), so a free face
    cools as 10 Euler steps of 0.1 s, not one of 1 s (which would overshoot below T_amb)."""
    sol = held_block(tmp_path, 8, c=0.0, cooling=LAMBDA)
    st = sol.state
    heat_step(sol, 1.0, 1.0, force=True)
    x = st.x
    centre = 0.01 + 4 * S
    top = (np.abs(x[0] - centre) < S) & (np.abs(x[1] - centre) < S) & (x[2] > 0.01 + 7 * S)
    expected = T_AMB + (T0 - T_AMB) * (1.0 - LAMBDA * 0.1) ** 10
    assert np.abs(st.temperature[top] - expected).max() < 1e-9
    assert st.temperature.min() > T_AMB
