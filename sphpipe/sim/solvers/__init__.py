"""The pressure-solver seam: one time-step strategy per solver, as SPlisHSPlasH's
``TimeStep`` classes. Each takes the :class:`~sphpipe.sim.solver.Solver` that owns the
state and the effects (walls, bonds and elastic forces, rigid bodies, heat, phase change,
emitters) and provides ``prime()``, ``choose_dt(vmax, amax)``, ``step(dt)`` and
``stats()``; the step of each is a short ordered list of named calls.

- ``wcsph``: weakly compressible SPH (Solenthaler 2007, Eq. 9), :mod:`.wcsph`.
- ``dfsph``: divergence-free SPH (Bender & Koschier 2015, 2017), :mod:`.dfsph`.
"""

from .dfsph import DFSPH
from .wcsph import WCSPH

TIME_STEPS = {"wcsph": WCSPH, "dfsph": DFSPH}


def time_step(name, solver):
    """The time-step strategy ``name`` over ``solver``."""
    return TIME_STEPS[name](solver)


__all__ = ["TIME_STEPS", "time_step", "WCSPH", "DFSPH"]
