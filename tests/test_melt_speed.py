"""Particles of a melting body leave no faster than the melt flows.

Particles shot out of a melting wax ball at 1-3 m/s (scenes/wax_ball_hot_plate.toml, where
the melt itself flows at 0.2 m/s). Two causes, found by following the fastest particle
step by step, and removed:

1. A solid that melts where it pressed on the floor (the ball's foot, compressed 2% by its
   weight through the contact pressure) became an unknown of the incompressible solve, which
   removed the compression within one 0.1 ms step: 0.66 m/s. The constant-density solve now
   removes start-of-step compression at no more than DFSPH.COMPRESSION_RATE per second.
2. The softening particles of a *rigid* material (elastic between t_solid and t_melt) carry
   explicit elastic waves, but only elastic materials set the P-wave bound of the step: the
   last softening particles ran at twice their bound and were thrown at 1-4 m/s
   (accelerations of 1e4 m/s^2). Materials.can_be_elastic now includes them.
"""

import numpy as np

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver
from sphpipe.sim.solvers.dfsph import DFSPH

from test_dfsph import obj, solver_for

WAX_BALL = "scenes/wax_ball_hot_plate.toml"
G = 9.81


def test_a_melting_ball_throws_nothing_faster_than_a_free_fall_from_its_top():
    # The wax ball at full scale (552 particles) through its whole melt (all liquid by
    # 0.86 s; run to 1.0 s of the scene's 1.5): energy
    # bounds every speed by a free fall from the ball's top, sqrt(2 g H) = 0.86 m/s (the
    # heat adds no kinetic energy). Measured: fastest particle over every step 0.74 m/s at
    # 0.021 s, the softening foot ringing in place between the ball and the floor before it
    # melts; the fastest liquid 0.67 m/s while the melt slumps (the liquid's 99th
    # percentile then 0.65 m/s: the flow, not an outlier). Before the two fixes: liquid at
    # 1.03 m/s at the foot's melt and 2.8 m/s from the last softening particles.
    # on dfsph, where the foot's compression was thrown out (auto now picks wcsph for a
    # solid that softens)
    model, st, bx = build(load_scene(WAX_BALL, overrides=['simulation.solver="dfsph"']))
    sol = Solver(model, st, bx)
    bound = np.sqrt(2.0 * G * float(st.x[2].max()))
    fastest = [0.0, 0.0]

    def on_step(s):
        sp = np.sqrt((s.state.v ** 2).sum(axis=0))
        if sp.max() > fastest[0]:
            fastest[:] = [float(sp.max()), s.time]

    sol.advance_to(1.0, on_step=on_step)
    assert (st.phase == 0).all()  # it did melt
    print(f"\nfastest particle {fastest[0]:.3f} m/s at {fastest[1]:.3f} s; bound {bound:.3f} m/s")
    assert fastest[0] <= bound


def test_rigid_materials_that_soften_carry_the_p_wave_bound():
    # the wax ball's material is rigid with t_solid 320 K < t_melt 330 K: elastic in
    # between, so its P-wave speed sqrt((lambda + 2G) / rho0) (E = 1e5 Pa, nu = 0.3,
    # rho0 = 900: 12.2 m/s) bounds DFSPH's step while such a particle moves, and WCSPH's
    # sound speed includes it
    model, st, bx = build(load_scene(WAX_BALL, overrides=['simulation.solver="dfsph"']))
    mats = model.materials
    assert mats.can_be_elastic.tolist() == [True]
    E, nu, rho = 1e5, 0.3, 900.0
    want = np.sqrt(E * (1 - nu) / ((1 + nu) * (1 - 2 * nu)) / rho)
    sol = Solver(model, st, bx)
    assert abs(sol.scheme.wave_speed - want) < 1e-9 * want
    assert model.sound_speed >= want * (1 - 1e-12)
    # straight from rigid to liquid (t_solid = t_melt): never elastic, no wave bound
    model2, _, _ = build(load_scene(WAX_BALL, overrides=["materials.wax.solidification_point=330"]))
    assert model2.materials.can_be_elastic.tolist() == [False]


def test_a_compressed_block_expands_at_a_rate_that_does_not_depend_on_the_step(tmp_path):
    # A liquid block squeezed to 2% above rest density (zero gravity, at rest, far from the
    # walls) and one dfsph step: the solve removes at most COMPRESSION_RATE dt of the
    # compression, so the block opens with a velocity divergence of at most
    # COMPRESSION_RATE (10 /s) whatever dt is: the largest speed, at the block's corners
    # (half-diagonal L), stays below COMPRESSION_RATE L. Without the rate cap the 1% cap
    # acts per step and the speed grows as 1/dt (measured: 3.0 m/s at 1e-4 s, 30 m/s at
    # 1e-5 s).
    speeds = {}
    for dt in (1e-4, 1e-5):
        sol = solver_for(tmp_path, obj("blob", "water", [0.2, 0.2, 0.2], [0.36, 0.36, 0.36]),
                         gravity="[0.0, 0.0, 0.0]")
        st = sol.state
        c = st.x.mean(axis=1, keepdims=True)
        st.x[:] = c + (st.x - c) * (1.02 ** (-1.0 / 3.0))
        sol._primed = False
        sol.step(dt)
        L = float(np.sqrt(((st.x - c) ** 2).sum(axis=0)).max())
        speeds[dt] = float(np.sqrt((st.v ** 2).sum(axis=0)).max())
    print(f"\nlargest speed: {speeds[1e-4]:.4f} m/s at dt 1e-4, {speeds[1e-5]:.4f} m/s at 1e-5; "
          f"rate bound {DFSPH.COMPRESSION_RATE * L:.4f} m/s")
    for v in speeds.values():
        assert 0.0 < v <= DFSPH.COMPRESSION_RATE * L
    assert speeds[1e-5] <= 1.5 * speeds[1e-4]
