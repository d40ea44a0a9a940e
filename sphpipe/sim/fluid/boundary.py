"""Walls as static particles with their own density and pressure.

"Dynamic boundary particles" after Crespo, Gómez-Gesteira, Dalrymple 2007: wall
particles sit on the fluid lattice, in enough layers that a wall particle next to the
fluid has a full kernel support (``wall_layers``). Each step a wall particle's number
density is its constant wall-wall sum plus the fluid's contribution, and its pressure
follows an equation of state; fluid and wall then push each other with the same
symmetric pressure term as two fluid particles (:func:`sphpipe.sim.fluid.equation_of_state.forces`).

Why not Akinci et al. 2012's mirrored pressure p_b = p_i: in the symmetric form the
mirror is not the derivative of any energy, and we measured it pumping energy into a
resting column (a bounce at the acoustic period that never decays); with the single
p_i/rho_i^2 term the fluid sinks into the wall (a resting column sank by 1.5
spacings). With its own pressure the wall is part of one energy, and the test of a
closed inviscid tank conserves it.

Wall stiffness: a wall particle next to compressed fluid sees compressed fluid on one
side of its support only, so its density deviation is about half the fluid's. Its
pressure modulus is therefore twice the stiffest material's k rho0, so that it pushes
back like the fluid itself. Measured on the hydrostatic tank: with 2x the bottom
layer's pressure scatter was 23 Pa against 112 Pa with 1x, and its mean pressure
0.99 rho g H.
"""

import math

import numpy as np
from numba import njit, prange

from ...phases import BOUNDARY
from ..effect import Effect
from ..kernels import wendland_c
from ...grid import ROWS, SortedGrid, cell_coords, neighbour_row


def wall_layers(s, h):
    """Layers of wall particles so that the innermost layer has a full kernel support."""
    return int(math.ceil(h / s - 1e-9)) + 1


@njit(cache=True, parallel=True, fastmath=True)
def wall_density(bx, bcells, bstatic, active, x, cell_start, dims, h, bdelta):
    """Number density of the wall particles ``active`` (indices): ``bstatic`` plus the
    contribution of the particles ``x`` (1/m^3), with the Wendland C2 density kernel of
    fluid.density. The others cannot meet fluid and keep their static density; the
    static wall-wall part itself is this sum with the walls as ``x`` and zero static."""
    c6 = wendland_c(h)
    ih = 1.0 / h
    bpx, bpy, bpz = bx[0], bx[1], bx[2]
    px, py, pz = x[0], x[1], x[2]
    for k in prange(active.shape[0]):
        i = active[k]
        s = 0.0
        cx, cy, cz = cell_coords(bcells[i], dims)
        for row in range(ROWS):
            a, b = neighbour_row(cell_start, cx, cy, cz, dims, row)
            for j in range(np.uint64(a), np.uint64(b)):
                d0 = bpx[i] - px[j]
                d1 = bpy[i] - py[j]
                d2 = bpz[i] - pz[j]
                q = min(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) * ih, 1.0)
                a = 1.0 - q
                s += a * a * a * a * (1.0 + 4.0 * q)
        bdelta[i] = bstatic[i] + c6 * s


@njit(cache=True, parallel=True)
def wall_pressure(bdelta, active, v0, modulus, bp, bpd, bvol):
    """p_b = K (delta_b v0 - 1), clamped at 0 (Pa), ``modulus`` K in Pa, for the active
    wall particles; also p_b/delta_b^2 and 1/delta_b as in fluid.pressure."""
    for k in prange(active.shape[0]):
        i = active[k]
        bp[i] = max(modulus * (bdelta[i] * v0 - 1.0), 0.0)
        bvol[i] = 1.0 / bdelta[i]
        bpd[i] = bp[i] * bvol[i] * bvol[i]


@njit(cache=True, parallel=True)
def cells_near_walls(bcell_start, dims, out):
    """Mark the cells whose 27-cell neighbourhood holds a wall particle."""
    for c in prange(out.shape[0]):
        cx, cy, cz = cell_coords(c, dims)
        near = False
        for row in range(ROWS):
            a, b = neighbour_row(bcell_start, cx, cy, cz, dims, row)
            if b > a:
                near = True
        out[c] = near


@njit(cache=True)
def retire_escaped(x, v, a, movable, phase, escaped, lo, hi, margin, spacing, open_top):
    """Splashes that leave an open-top container over its walls.

    A particle that is outside the walls in x or y (by more than ``margin``) while above
    their top edge, or within ``margin`` below it, has gone over a wall (not through it):
    the band below the edge catches a splash that drifts outward over the wall's top
    while it drops back (measured: a particle of the full-scale dam break's run-up jet
    crossed the margin 0.7 mm below the edge at t = 0.82 s and stopped the run as a
    leak). It is marked ``escaped``, keeps falling
    ballistically, and once it reaches the floor's level it is fixed there (phase 3,
    "boundary or fixed", no longer moved). The leak check skips escaped particles, so
    a splash does not stop a long run; a particle outside the walls that did not go
    over them is still a leak. Returns the number of particles fixed by this call.
    """
    fixed = 0
    for i in range(x.shape[1]):
        if not movable[i]:
            continue
        out_xy = (x[0, i] < lo[0] - margin or x[0, i] > hi[0] + margin
                  or x[1, i] < lo[1] - margin or x[1, i] > hi[1] + margin)
        if open_top and out_xy and x[2, i] > hi[2] - margin:
            escaped[i] = True
        if escaped[i] and x[2, i] <= lo[2] + 0.5 * spacing:
            x[2, i] = lo[2] + 0.5 * spacing
            for k in range(3):
                v[k, i] = 0.0
                a[k, i] = 0.0
            movable[i] = False
            phase[i] = BOUNDARY
            fixed += 1
    return fixed


class Splashes(Effect):
    """Splashes over the walls of an open tank settle on the ground outside it, at the
    end of every step (:func:`retire_escaped`); ``fixed`` counts them."""

    name = "splashes"

    def __init__(self, model):
        self.fixed = 0

    def after_step(self, ctx):
        m, st = ctx.model, ctx.state
        self.fixed += retire_escaped(st.x, st.v, st.a, st.movable, st.phase, st.escaped,
                                     m.lo, m.hi, m.h, m.spacing, m.open_top)
        return None


class Walls:
    """The container's wall particles on the solver's grid, with their per-step state.

    Attributes (Nb wall particles, sorted by cell once: they never move)
    ----------
    x : (3, Nb) float64, positions (m).
    cell_start : (ncell+1,) int64; cells : (Nb,) int64.
    static : (Nb,) float64, wall-wall part of the number density (1/m^3).
    active : indices of the walls within h of the inside, the only ones fluid can reach.
    near : (ncell,) bool, grid cells with wall particles within reach.
    delta, p, pd, vol : (Nb,) float64, number density (1/m^3), pressure (Pa),
        p/delta^2 (Pa m^6) and 1/delta (m^3).
    """

    def __init__(self, positions, grid, model):
        nb = positions.shape[0]
        sg = SortedGrid(grid, nb)
        xt = np.ascontiguousarray(np.asarray(positions, dtype=np.float64).T)
        sg.sort(xt)
        self.x = np.ascontiguousarray(xt[:, sg.order])
        self.cell_start = sg.cell_start
        self.cells = np.empty(nb, dtype=np.int64)
        sg.sorted_cells(self.cells)
        self.static = np.empty(nb)
        wall_density(self.x, self.cells, np.zeros(nb), np.arange(nb), self.x, self.cell_start,
                     grid.dims, model.h, self.static)
        self.delta = self.static.copy()
        self.p = np.zeros(nb)
        self.pd = np.zeros(nb)
        self.vol = 1.0 / self.delta
        gap = np.maximum(np.maximum(model.lo[:, None] - self.x, self.x - model.hi[:, None]), 0.0)
        if model.open_top:
            gap[2] = np.maximum(model.lo[2] - self.x[2], 0.0)
        self.active = np.flatnonzero(np.sqrt((gap**2).sum(axis=0)) < model.h).astype(np.int64)
        self.near = np.zeros(grid.ncell, dtype=np.bool_)
        cells_near_walls(self.cell_start, grid.dims, self.near)

    def update(self, x, cell_start, dims, model):
        """Density and pressure of the reachable walls from the fluid positions ``x``."""
        wall_density(self.x, self.cells, self.static, self.active, x, cell_start, dims,
                     model.h, self.delta)
        wall_pressure(self.delta, self.active, model.v0, model.wall_modulus, self.p, self.pd,
                      self.vol)
