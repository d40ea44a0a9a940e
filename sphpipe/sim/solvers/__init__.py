"""The pressure-solver seam: one time-step strategy per solver, as SPlisHSPlasH's
``TimeStep`` classes. Each takes the run's :class:`~sphpipe.sim.effect.StepContext` (the
state, the walls, the grid, the effects) and provides ``prime()``, ``bounds(vmax, amax)``
(its entries of the step's bounds table), ``step(dt)``, ``pair_list()``, ``stats()``
(counters for the frames) and ``end_frame()`` (a frame time is reached: DFSPH's frame
pressure is its mean over the steps since the last); the step of each is a short
ordered list of named calls, the effects' hooks among them (sim/effect.py).

- ``wcsph``: weakly compressible SPH (Solenthaler 2007, Eq. 9), :mod:`.wcsph`.
- ``dfsph``: divergence-free SPH (Bender & Koschier 2015, 2017), :mod:`.dfsph`.
"""

from .dfsph import DFSPH
from .wcsph import WCSPH

TIME_STEPS = {"wcsph": WCSPH, "dfsph": DFSPH}


def time_step(name, ctx):
    """The time-step strategy ``name`` over the step context ``ctx``."""
    return TIME_STEPS[name](ctx)


__all__ = ["TIME_STEPS", "time_step", "WCSPH", "DFSPH"]
