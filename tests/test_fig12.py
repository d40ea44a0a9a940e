"""Solenthaler 2007, Figs. 12-13: hot liquid chocolate meets cold cream and freezes to a
shell (scenes/fig12_shell.toml) or a partial shell (scenes/fig13_partial_shell.toml),
both poured in by a nozzle (sim/fluid/emitter.py), run to their end at --scale 0.5 (225-273
chocolate particles in 4,000 of cream)."""

from pathlib import Path

import numpy as np
import pytest

from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.solver import Solver

from solver_paths import solver_overrides

SCENES = Path(__file__).resolve().parents[1] / "scenes"
# the scene's solver (auto: wcsph, the scene has elastic materials) in make test; dfsph,
# the incompressible solver, in make test-slow (issue 12: every outcome on both solvers)
SOLVERS = ["auto", pytest.param("dfsph", marks=pytest.mark.slow),
           pytest.param("implicit", marks=pytest.mark.slow),
           pytest.param("corotated", marks=pytest.mark.slow)]  # issue 30   # issue 13: implicit elasticity


def run_to_end(name, solver="auto"):
    loaded = load_scene(SCENES / f"{name}.toml", scale=0.5,
                        overrides=solver_overrides(solver))
    model, st, bx = build(loaded)
    sol = Solver(model, st, bx)
    sol.advance_to(loaded.scene.simulation.duration)
    # the chocolate: the emitter's particles (object ids after the objects'), all poured
    drop = st.object_id == len(loaded.scene.objects)
    assert not st.waiting[drop].any()
    x = st.x[:, drop]
    solid = st.phase[drop] != 0
    r = np.sqrt(((x - x.mean(axis=1, keepdims=True)) ** 2).sum(axis=0))
    bodies = set(st.body_id[drop][solid].tolist())
    # which liquid chocolate particles touch the cream: a cream particle nearer than 1.25
    # spacings, a direct neighbour with no solid between (a shell one particle thick leaves
    # the liquid behind it a spacing from the cream, within h = 2 spacings)
    cream = st.x[:, ~drop & (st.phase == 0)]
    liquid = x[:, ~solid]
    d2 = ((liquid[:, :, None] - cream[:, None, :]) ** 2).sum(axis=0)
    touch = (d2 < (1.25 * model.spacing) ** 2).any(axis=1)
    # which liquid chocolate has solid chocolate above it (within 1.5 spacings across): a
    # closed shell covers all of it, a cup open to the air none of the middle
    S = x[:, solid]
    across = np.sqrt(((liquid[:2, :, None] - S[:2, None, :]) ** 2).sum(axis=0)) < 1.5 * model.spacing
    covered = (across & (S[2][None, :] > liquid[2][:, None])).any(axis=1)
    return model.spacing, x, solid, r, bodies, touch, covered


@pytest.mark.parametrize("solver", SOLVERS)
def test_fig12_hot_liquid_ends_as_a_solid_shell_around_liquid(solver):
    """The chocolate is partly solid and partly liquid at the end, in one solid body, and
    the liquid is inside: its mean distance from the lump's centre is less than 0.6 of
    the solid's (measured 0.40), and the solid encloses it (the paper's shell): at most
    a fifth of the liquid chocolate has a cream particle as a direct neighbour (measured:
    0.10) and every liquid particle has solid above it: the shell is closed (with chocolate
    at 1300 kg/m^3 it floated at the surface in a cup open to the air, 45% covered).
    Measured 92% solid. At full scale, by the same criteria in a hand run of this
    function's measurement at scale 1 (429 s on one thread): 92% solid, ratio 0.39, no
    liquid touching the cream, all of it covered above and below (without the scene's
    cold air, 40% covered above: the jet's crater stayed open over it)."""
    s, x, solid, r, bodies, touch, covered = run_to_end("fig12_shell", solver)
    ratio = r[~solid].mean() / r[solid].mean()
    print(f"\nsolid share {solid.mean():.2f}; liquid at {r[~solid].mean() / s:.2f} S from the "
          f"centre, solid at {r[solid].mean() / s:.2f} S (ratio {ratio:.2f}); bodies {len(bodies)}; "
          f"liquid touching the cream {touch.mean():.2f}, covered by solid above {covered.mean():.2f}")
    assert touch.mean() <= 0.2
    assert covered.all()
    assert 0.3 < solid.mean() < 0.97
    assert ratio < 0.6
    assert len(bodies) == 1


@pytest.mark.parametrize("solver", SOLVERS)
def test_fig13_floating_hot_liquid_freezes_to_a_partial_shell(solver):
    """The chocolate floats on the cream; at the end its lower part (in the cream) is
    solid and its upper part (in the air) liquid: the liquid's mean height is above the
    solid's by more than a quarter spacing, and both are present. The solid is a cup (the
    paper's partial shell): the lowest fifth of the chocolate is all solid, and at most a
    tenth of the liquid has a cream particle as a direct neighbour (measured: none)."""
    s, x, solid, r, bodies, touch, covered = run_to_end("fig13_partial_shell", solver)
    lift = x[2, ~solid].mean() - x[2, solid].mean()
    low = x[2] <= np.percentile(x[2], 20)
    print(f"\nsolid share {solid.mean():.2f}; the liquid is {lift / s:.2f} S above the solid; "
          f"bodies {len(bodies)}; lowest fifth solid {solid[low].mean():.2f}; liquid touching "
          f"the cream {touch.mean():.2f}")
    assert solid[low].all()
    assert touch.mean() <= 0.1
    assert 0.2 < solid.mean() < 0.9
    assert lift > 0.25 * s
