"""A neighbour list built once per step: every pair within h, with its kernel gradient.
It is the one traversal of the incompressible step (solvers/dfsph.py): the number
density, the solves' factors and iterations, viscosity, contact, surface tension, heat
and the bonds of freezing particles all read it; the bond table at the start
(bonds.bond_table) and the reference query :func:`neighbour_pairs` are built on it too.
The weakly compressible step keeps its own cell walks for density and forces
(solvers/wcsph.py) and builds the list for surface tension, heat and freezing bonds.

Built from the cell walk of :mod:`sphpipe.grid` (the cell-sorted particles, the
9 contiguous x-rows of the 27 cells around a particle) in one parallel pass into rows of
a fixed stride: particle i's neighbours are ``nbr[off[i]:end[i]]`` (i itself excluded),
wall neighbours ``bnbr[boff[i]:bend[i]]`` likewise (a count-then-fill CSR build took
twice as long: 37 of a 63 ms step on the 39k dam break). Per pair the list keeps the Wendland C2 gradient
with respect to x_i, ``grad[:, k] = -gf(r) (x_i - x_j)`` (kernels.wendland_gf), so an
iteration reads three numbers per pair instead of recomputing a distance and a kernel.
The build also sums the number density delta_i = sum_j W_ij over particles and walls
(Mueller 2005, as fluid.density).
"""

import math

import numpy as np
from numba import njit, prange

from ..kernels import wendland, wendland_gf
from ...grid import ROWS, cell_coords, neighbour_row
from ..registry import SCRATCH, SOLVER


@njit(cache=True, inline="always")
def _store(d0, d1, d2, r2, h, j, k, write, nbr, grad):
    """Entry k of a row: neighbour j at offset (d0, d1, d2) = x_i - x_j, |.|^2 = r2, and
    grad_i W_ij = -gf(r) (x_i - x_j) (only when ``write``: a full row is counted, not
    written). Returns W_ij for the number density."""
    r = math.sqrt(r2)
    if write:
        g = wendland_gf(r, h)
        nbr[k] = j
        grad[0, k] = -g * d0
        grad[1, k] = -g * d1
        grad[2, k] = -g * d2
    return wendland(r, h)


@njit(cache=True, parallel=True)
def _fill(x, cells, cell_start, bx, bcell_start, wall_near, dims, h, skip, stride, bstride,
          count, bcount, nbr, grad, bnbr, bgrad, delta):
    """Rows of the list (particle i's at i * stride, walls' at i * bstride; a row that
    would overflow is counted in full and written up to its stride, and the caller
    builds again with a wider one) and the number density delta (1/m^3)."""
    h2 = h * h
    w0 = wendland(0.0, h)
    px, py, pz = x[0], x[1], x[2]
    bpx, bpy, bpz = bx[0], bx[1], bx[2]
    for i in prange(px.shape[0]):
        k0 = i * stride
        kb0 = i * bstride
        c = 0
        cb = 0
        s = w0
        if not skip[i]:
            cx, cy, cz = cell_coords(cells[i], dims)
            near = wall_near[cells[i]]
            xi, yi, zi = px[i], py[i], pz[i]
            ui = np.uint64(i)
            for row in range(ROWS):
                a, b = neighbour_row(cell_start, cx, cy, cz, dims, row)
                # unsigned indices: no negative-index wraparound in the loads
                for j in range(np.uint64(a), np.uint64(b)):
                    d0 = xi - px[j]
                    d1 = yi - py[j]
                    d2 = zi - pz[j]
                    r2 = d0 * d0 + d1 * d1 + d2 * d2
                    if r2 < h2 and j != ui:
                        s += _store(d0, d1, d2, r2, h, j, k0 + c, c < stride, nbr, grad)
                        c += 1
                if near:
                    a, b = neighbour_row(bcell_start, cx, cy, cz, dims, row)
                    for j in range(np.uint64(a), np.uint64(b)):
                        d0 = xi - bpx[j]
                        d1 = yi - bpy[j]
                        d2 = zi - bpz[j]
                        r2 = d0 * d0 + d1 * d1 + d2 * d2
                        if r2 < h2:
                            s += _store(d0, d1, d2, r2, h, j, kb0 + cb, cb < bstride,
                                        bnbr, bgrad)
                            cb += 1
        count[i] = c
        bcount[i] = cb
        delta[i] = s


@njit(cache=True, parallel=True)
def _bounds(stride, bstride, count, bcount, off, end, boff, bend):
    for i in prange(count.shape[0]):
        off[i] = i * stride
        end[i] = i * stride + count[i]
        boff[i] = i * bstride
        bend[i] = i * bstride + bcount[i]


class NeighbourList:
    """Pairs within h of every particle of one step, in the cell-sorted order.

    Attributes
    ----------
    off, end : (N,) int64, particle i's neighbours are nbr[off[i]:end[i]] (rows of a
        fixed stride: one pass writes them, nothing is compacted).
    boff, bend : (N,) int64, the same for its wall neighbours in bnbr.
    grad, bgrad are float32: the iterations read them many times per step and are bound by
    memory (float32 took the 39k dam-break step from 45.4 to 41.7 ms); a pair's two
    entries are exact negatives of each other either way, so pair forces stay
    antisymmetric and momentum is conserved to round-off (tests/test_dfsph.py).
    nbr : uint32 particle neighbours (unsigned: the loops that index with them skip
        Numba's negative-index wraparound); grad : (3, K) float32 grad_i W_ij (1/m^4).
    bnbr : uint32 wall neighbours (indices into Walls.x); bgrad : (3, Kb).
    count, bcount : (N,) int64 neighbours and wall neighbours of each particle.
    """

    # per-particle arrays (sim/registry.py): the step's list, by solver index
    PARTICLE_ARRAYS = {k: (SOLVER, SCRATCH) for k in ("count", "bcount", "off", "end",
                                                       "boff", "bend")}

    def __init__(self, n, stride=48, bstride=48):
        self.n = n
        self.count = np.zeros(n, dtype=np.int64)
        self.bcount = np.zeros(n, dtype=np.int64)
        self.off = np.zeros(n, dtype=np.int64)
        self.end = np.zeros(n, dtype=np.int64)
        self.boff = np.zeros(n, dtype=np.int64)
        self.bend = np.zeros(n, dtype=np.int64)
        self._alloc(stride, bstride)

    def _alloc(self, stride, bstride):
        self.stride, self.bstride = stride, bstride
        self.nbr = np.zeros(max(stride * self.n, 1), dtype=np.uint32)
        self.grad = np.zeros((3, max(stride * self.n, 1)), dtype=np.float32)
        self.bnbr = np.zeros(max(bstride * self.n, 1), dtype=np.uint32)
        self.bgrad = np.zeros((3, max(bstride * self.n, 1)), dtype=np.float32)

    @property
    def pairs(self):
        """Particle-particle entries in use (each unordered pair counted twice)."""
        return int(self.count.sum())

    def build(self, x, cells, cell_start, walls, dims, h, skip, delta):
        """Fill the list for positions ``x`` (3, N) sorted by cell; particles with
        ``skip`` (emitters' waiting ones) get empty rows. Writes delta (N,). A row
        longer than the stride widens it (by half again) and the pass is repeated:
        a steady run allocates nothing."""
        while True:
            _fill(x, cells, cell_start, walls.x, walls.cell_start, walls.near, dims, h, skip,
                  self.stride, self.bstride, self.count, self.bcount, self.nbr, self.grad,
                  self.bnbr, self.bgrad, delta)
            c, cb = int(self.count.max(initial=0)), int(self.bcount.max(initial=0))
            if c <= self.stride and cb <= self.bstride:
                break
            self._alloc(max(self.stride, c + c // 2), max(self.bstride, cb + cb // 2))
        _bounds(self.stride, self.bstride, self.count, self.bcount, self.off, self.end,
                self.boff, self.bend)


class NoWalls:
    """No wall particles, for the pair list of particles alone (:func:`points_list`)."""

    def __init__(self, ncell):
        self.x = np.zeros((3, 0))
        self.cell_start = np.zeros(ncell + 1, dtype=np.int64)
        self.near = np.zeros(ncell, dtype=np.bool_)


def points_list(x, h, lo, hi):
    """The pair list of points ``x`` (3, N) alone, on their own grid over [lo, hi]:
    returns (list, order) where row k belongs to point order[k] and its entries are
    sorted slots (point order[nbr[e]]), in the cell walk's order."""
    from ...grid import Grid, SortedGrid

    n = x.shape[1]
    g = Grid(lo, hi, h)
    sg = SortedGrid(g, n)
    sg.sort(x)
    xs = np.ascontiguousarray(x[:, sg.order])
    cells = np.empty(n, dtype=np.int64)
    sg.sorted_cells(cells)
    nl = NeighbourList(n)
    nl.build(xs, cells, sg.cell_start, NoWalls(g.ncell), g.dims, h,
             np.zeros(n, dtype=np.bool_), np.zeros(n))
    return nl, sg.order


@njit(cache=True)
def _pair_rows(order, off, end, nbr, fill, out):
    """Count the pairs (i < j by point index) of a points_list, or write them into out."""
    k = 0
    for a in range(order.shape[0]):
        i = order[a]
        for e in range(off[a], end[a]):
            j = order[nbr[e]]
            if i < j:
                if fill:
                    out[k, 0] = i
                    out[k, 1] = j
                k += 1
    return k


def neighbour_pairs(x, h, lo=None, hi=None):
    """All unordered pairs (i, j), i < j, with |x_i - x_j| < h, from the pair list's
    traversal (:func:`points_list`): what every pass of the step sees, for tests and
    tools. ``x`` (N, 3); returns an (M, 2) int64 array of indices into ``x``, rows
    sorted."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    lo = x.min(axis=0) if lo is None else np.asarray(lo, dtype=np.float64)
    hi = x.max(axis=0) + 1e-12 if hi is None else np.asarray(hi, dtype=np.float64)
    nl, order = points_list(np.ascontiguousarray(x.T), h, lo, hi)
    m = _pair_rows(order, nl.off, nl.end, nl.nbr, False, np.empty((0, 2), dtype=np.int64))
    out = np.empty((m, 2), dtype=np.int64)
    _pair_rows(order, nl.off, nl.end, nl.nbr, True, out)
    return out[np.lexsort((out[:, 1], out[:, 0]))]
