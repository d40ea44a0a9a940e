"""Ambient cooling: the air relaxes the free surface towards the ambient temperature
(scene keys ``heat.surface_cooling`` and ``heat.ambient_temperature``, scheduled by
``heat.cooling_schedule``), weighted by how much of a free surface a particle is.

    dT_i/dt += -lambda w_i (T_i - T_amb)

with the surface weight w_i in [0, 1] from the length of the particle's surface normal
n_i = h sum_j V_j grad W_ij over particles and walls (the normal of Akinci et al. 2013)
against a flat lattice surface's (:func:`surface_weight`): 0 inside, 1 at a free
surface. Not the number-density deficit, which it was until measured failing: under
WCSPH the pressure is clamped at zero, so a resting free surface packs until its number
density is the rest density, and its deficit (the old weight) is 0 (the top of a liquid
pool measured delta / delta0 = 0.97-1.00: it never cooled).

An effect (sim/effect.py): its ``heating`` adds to the rate the heat pass integrates
(sim/thermal/heat.py), and its relaxation rate bounds the heat sub-step (0.5 / lambda).
"""

import math

import numpy as np
from numba import njit, prange

from ..effect import Effect, scheduled
from ..kernels import wendland_gf
from ..model import lattice_volume
from ..registry import SCRATCH, SOLVER

# the normal's length (share of a flat surface's) below which a particle is inside (the
# normals of a disordered liquid's inside scatter up to about this) and above which it
# is all surface
SURFACE_FROM, SURFACE_FULL = 0.25, 0.75


def flat_surface_normal(s, h):
    """|n| = |h sum_j v0 grad W_ij| of a particle on the flat top face of a cubic lattice of
    spacing s (the neighbours below and beside it): the normal's length that counts as a
    whole free surface (:func:`surface_weight`)."""
    m = int(math.ceil(h / s)) + 1
    r = np.arange(-m, m + 1) * s
    X, Y, Z = np.meshgrid(r, r, -np.arange(0, m + 1) * s, indexing="ij")
    d = np.stack([X.ravel(), Y.ravel(), Z.ravel()])
    q = np.sqrt((d ** 2).sum(axis=0))
    keep = (q > 0) & (q < h)
    g = np.array([wendland_gf(float(v), h) for v in q[keep]])
    # grad_i W_ij = -gf(r) (x_i - x_j), x_i - x_j = -d
    return abs(h * lattice_volume(s, h) * float(np.sum(g * d[2, keep])))


@njit(cache=True, parallel=True)
def surface_weight(off, end, nbr, grad, boff, bend, bnbr, bgrad, vol, bvol, h, flat, out):
    """out[i] in [0, 1]: how much of a free surface particle i is, from its surface normal
    n_i = h sum_j V_j grad_i W_ij over the step's pair list (particles and walls: a
    particle against a wall is not in the air): 0 where |n_i| / flat <= SURFACE_FROM, 1
    from SURFACE_FULL on, linear between (``flat``: :func:`flat_surface_normal`). A
    particle without neighbours (an emitter's waiting one: its row is empty) gets 0."""
    span = SURFACE_FULL - SURFACE_FROM
    for i in prange(off.shape[0]):
        n0 = 0.0
        n1 = 0.0
        n2 = 0.0
        for k in range(off[i], end[i]):
            v = vol[nbr[k]]
            n0 += v * grad[0, k]
            n1 += v * grad[1, k]
            n2 += v * grad[2, k]
        for k in range(boff[i], bend[i]):
            v = bvol[bnbr[k]]
            n0 += v * bgrad[0, k]
            n1 += v * bgrad[1, k]
            n2 += v * bgrad[2, k]
        q = h * math.sqrt(n0 * n0 + n1 * n1 + n2 * n2) / flat
        w = min(max((q - SURFACE_FROM) / span, 0.0), 1.0)
        out[i] = w if end[i] > off[i] else 0.0


@njit(cache=True, parallel=True)
def ambient_cooling(weight, temperature, rate_coefficient, ambient, rate):
    """rate += -lambda w_i (T_i - T_amb) with the surface weight w_i (:func:`surface_weight`):
    0 inside, 1 at a free surface. rate_coefficient : lambda (1/s)."""
    for i in prange(weight.shape[0]):
        rate[i] -= rate_coefficient * weight[i] * (temperature[i] - ambient)


class AmbientCooling(Effect):
    """The air's cooling of the free surface (scene keys ``heat.surface_cooling``,
    ``heat.ambient_temperature``, ``heat.cooling_schedule``)."""

    # per-particle arrays (sim/registry.py): the step's surface weights
    PARTICLE_ARRAYS = {"weight": (SOLVER, SCRATCH)}

    name = "cooling"

    def __init__(self, model, n):
        hs = model.heat
        self.model = model
        self.rate_coefficient = 0.0 if hs is None else float(hs.surface_cooling)
        self.ambient = 0.0 if hs is None else float(hs.ambient_temperature)
        self.schedule = None if hs is None else hs.cooling_intervals
        self.weight = np.zeros(n if self.rate_coefficient > 0.0 else 0)
        self.flat = flat_surface_normal(model.spacing, model.h)

    def heats(self):
        return self.rate_coefficient > 0.0

    def heat_interval(self):
        """Explicit Euler relaxes stably and without overshoot for dt < 1 / lambda; the
        heat pass keeps its sub-steps within 0.5 / lambda (s)."""
        return 0.5 / self.rate_coefficient if self.rate_coefficient > 0.0 else math.inf

    def heating(self, ctx, t, rate):
        """rate += the cooling at time t, while its schedule is on. Particles waiting in an
        emitter have no neighbours in the list and keep their temperature: they are not in
        the air."""
        if self.rate_coefficient <= 0.0 or not scheduled(self.schedule, t):
            return
        st, p = ctx.state, ctx.pair_list()
        surface_weight(p.off, p.end, p.nbr, p.grad, p.boff, p.bend, p.bnbr, p.bgrad,
                       st.vol, ctx.walls.vol, ctx.model.h, self.flat, self.weight)
        ambient_cooling(self.weight, st.temperature, self.rate_coefficient, self.ambient,
                        rate)
