"""Uniform-grid neighbour search (cell size = support radius h), O(N) and parallel: the
grid both the simulation (sim/) and the surface (surface/) walk; the layer below both.

Particles are sorted by cell every step with a counting sort, so the particles of
one cell are contiguous and, because cells are numbered x-fastest, so are the three
cells of one x-row. A neighbour query therefore walks 9 contiguous index ranges
instead of 27 cells, through :func:`neighbour_row`, the one traversal every pass uses:
the pair list's build (sim/neighbours/pair_list.py), which every pass of the incompressible
step and the heat pass read, the weakly compressible step's density and forces, the
walls' density, and the surface's nearest-particle query.

Positions outside the grid are clamped into the border cells. Clamping is monotone,
so two particles closer than h still land in the same or adjacent cells: queries stay
exact, only slower, for particles that leave the grid (an open-top container).
"""

import numpy as np
from numba import njit, prange


class Grid:
    """Geometry of the uniform grid: ``origin`` (3,) m, ``cell`` m, ``dims`` (3,) int64.

    The cell is made larger than the query radius by a relative 1e-9: binning rounds
    (x - origin) / cell, and without the margin two points an ulp closer than h could
    land two cells apart and be missed.
    """

    __slots__ = ("origin", "cell", "dims")

    def __init__(self, lo, hi, cell):
        lo = np.asarray(lo, dtype=np.float64)
        hi = np.asarray(hi, dtype=np.float64)
        self.cell = float(cell) * (1.0 + 1e-9)
        self.dims = np.maximum(np.ceil((hi - lo) / self.cell).astype(np.int64), 1)
        self.origin = lo

    @property
    def ncell(self):
        return int(np.prod(self.dims))


@njit(cache=True, parallel=True)
def compute_cells(x, origin, cell, dims, out):
    """Linear cell index (x fastest) of every position in ``x`` (3, N), clamped into the grid."""
    inv = 1.0 / cell
    nx, ny, nz = dims[0], dims[1], dims[2]
    for i in prange(x.shape[1]):
        cx = min(max(int(np.floor((x[0, i] - origin[0]) * inv)), 0), nx - 1)
        cy = min(max(int(np.floor((x[1, i] - origin[1]) * inv)), 0), ny - 1)
        cz = min(max(int(np.floor((x[2, i] - origin[2]) * inv)), 0), nz - 1)
        out[i] = cx + nx * (cy + ny * cz)


@njit(cache=True)
def counting_sort(cells, ncell, cell_start, order, counts):
    """Stable counting sort by cell.

    Fills ``cell_start`` (ncell+1) with the first sorted index of every cell and
    ``order`` (N) with the old index of each sorted slot. ``counts`` (ncell) is
    scratch. Stable, so equal input gives identical output (determinism).
    """
    counts[:] = 0
    for i in range(cells.shape[0]):
        counts[cells[i]] += 1
    cell_start[0] = 0
    for c in range(ncell):
        cell_start[c + 1] = cell_start[c] + counts[c]
        counts[c] = cell_start[c]
    for i in range(cells.shape[0]):
        c = cells[i]
        order[counts[c]] = i
        counts[c] += 1


@njit(cache=True, inline="always")
def cell_coords(c, dims):
    """(cx, cy, cz) of linear cell index ``c``; decode once per particle, not per row
    (integer division is the most expensive instruction of a row lookup)."""
    nx, ny = dims[0], dims[1]
    return c % nx, (c // nx) % ny, c // (nx * ny)


@njit(cache=True, inline="always")
def row_range(cell_start, cx, cy, cz, dims, dy, dz):
    """Index range [start, end) of the x-row of 3 cells around (cx, cy, cz) offset by (dy, dz).

    Returns (0, 0) when the row lies outside the grid.
    """
    nx, ny, nz = dims[0], dims[1], dims[2]
    y = cy + dy
    z = cz + dz
    if y < 0 or y >= ny or z < 0 or z >= nz:
        return 0, 0
    x0 = max(cx - 1, 0)
    x1 = min(cx + 1, nx - 1)
    base = nx * (y + ny * z)
    return cell_start[base + x0], cell_start[base + x1 + 1]


# the x-rows of 3 cells that cover the 27 cells around a cell: every pass that walks
# neighbours walks these, through neighbour_row, in one order (z, then y, outer)
ROWS = 9


@njit(cache=True, inline="always")
def neighbour_row(cell_start, cx, cy, cz, dims, k):
    """Index range [start, end) of the ``k``-th (0 .. ROWS - 1) x-row of 3 cells around
    cell (cx, cy, cz): the one neighbour traversal. A pass walks
    ``for k in range(ROWS): a, b = neighbour_row(...)`` over particles (or wall particles,
    with their own ``cell_start``) sorted by cell; (0, 0) for a row outside the grid."""
    return row_range(cell_start, cx, cy, cz, dims, k % 3 - 1, k // 3 - 1)


# the cells around a cell, itself included (a pass over cells, not particles)
CELLS = 27


@njit(cache=True, inline="always")
def neighbour_cell(cx, cy, cz, dims, k):
    """Linear index of the ``k``-th (0 .. CELLS - 1) of the 27 cells around cell
    (cx, cy, cz), x fastest, or -1 where it lies outside the grid."""
    x, y, z = cx + k % 3 - 1, cy + (k // 3) % 3 - 1, cz + k // 9 - 1
    nx, ny, nz = dims[0], dims[1], dims[2]
    if x < 0 or y < 0 or z < 0 or x >= nx or y >= ny or z >= nz:
        return -1
    return x + nx * (y + ny * z)


@njit(cache=True, parallel=True)
def gather_vec(src, order, dst):
    """dst[:, i] = src[:, order[i]] for (3, N) arrays."""
    for i in prange(order.shape[0]):
        k = order[i]
        dst[0, i] = src[0, k]
        dst[1, i] = src[1, k]
        dst[2, i] = src[2, k]


@njit(cache=True, parallel=True)
def gather(src, order, dst):
    for i in prange(order.shape[0]):
        dst[i] = src[order[i]]


class SortedGrid:
    """A grid plus the buffers of one sort: reused every step, allocated once."""

    # per-particle arrays (sim/registry.py's terms, written out: this layer is below sim)
    PARTICLE_ARRAYS = {"cells": ("solver", "scratch"), "order": ("solver", "scratch")}

    def __init__(self, grid, n):
        self.grid = grid
        self.cell_start = np.zeros(grid.ncell + 1, dtype=np.int64)
        self.counts = np.zeros(grid.ncell, dtype=np.int64)
        self.cells = np.zeros(n, dtype=np.int64)
        self.order = np.zeros(n, dtype=np.int64)

    def sort(self, x):
        """Bin ``x`` (3, N) and compute the permutation; ``self.cells`` is in old order."""
        g = self.grid
        compute_cells(x, g.origin, g.cell, g.dims, self.cells)
        counting_sort(self.cells, g.ncell, self.cell_start, self.order, self.counts)

    def sorted_cells(self, out):
        gather(self.cells, self.order, out)
