"""Sparse blocks: phi only near particles, marching cubes only where the surface is.

The node lattice origin + dx (i, j, k) is cut into blocks of B x B x B cells; block b
holds the nodes b B .. b B + B along each axis, so neighbouring blocks share a face of
nodes. A block is active when one of its nodes lies within the influence radius of a
particle (nodes elsewhere are outside, phi = i_r, and cost nothing). phi is evaluated on
the active blocks only, in parallel over (block, z-layer); a node is computed from its
global index, so a node shared by two blocks gets bitwise the same value in both.

Marching cubes (scikit-image, Lewiner et al. 2003) then runs once over the blocks that
have a sign change, stacked along x into one array, with a mask that switches off the
cubes spanning the seam between two stacked blocks (skimage's ``mask`` selects a cube
by its upper corner). A vertex on a shared block face is produced by both blocks from
the same two node values, so it is the same edge crossing: ``weld`` merges the copies by
their global edge, which makes the mesh watertight across blocks.

Why not one dense grid: a frame with splashes spans a bounding box that is ~90% empty
(the 40k dam break at t = 0.35 s: 3.4 M nodes, 10% of them near particles).
"""

import math

import numpy as np
from numba import njit, prange

from .implicit import node_row, row_size

BLOCK = 16  # cells per block edge; 17^3 nodes, 20% of them shared with a neighbour
MAX_NODES = 2 ** 20  # per axis of the node lattice


@njit(cache=True)
def mark_active(px, py, pz, lo, dx, ir, block, nb, active):
    """Set active[bx, by, bz] for every block holding a node within ir of a particle.

    Conservative (the particle's bounding cube, not its ball). ``nb`` (3,) blocks per axis.
    """
    inv = 1.0 / dx
    for p in range(px.shape[0]):
        xs = (px[p], py[p], pz[p])
        b0 = np.empty(3, dtype=np.int64)
        b1 = np.empty(3, dtype=np.int64)
        for a in range(3):
            i0 = int(math.ceil((xs[a] - ir - lo[a]) * inv))
            i1 = int(math.floor((xs[a] + ir - lo[a]) * inv))
            # node i lies in blocks ceil((i - B) / B) .. floor(i / B)
            b0[a] = max(-((block - i0) // block), 0)
            b1[a] = min(i1 // block, nb[a] - 1)
        for bz in range(b0[2], b1[2] + 1):
            for by in range(b0[1], b1[1] + 1):
                for bx in range(b0[0], b1[0] + 1):
                    active[bx, by, bz] = True


@njit(cache=True, parallel=True)
def evaluate_blocks(blocks, lo, dx, block, px, py, pz, cell_start, gorigin, gcell, gdims, ir,
                    radius, iso, t_low, t_high, correct, outside, tiny, nthreads, phi):
    """phi - iso on the (B+1)^3 nodes of each block in ``blocks`` (M, 3) -> phi (M, B+1,
    B+1, B+1).

    Work is dealt out in chunks that take every nch-th block: blocks come sorted by z, and
    Numba hands each thread one contiguous range, so contiguous chunks would give one
    thread the dense bottom of a tank and the other the empty air above it. Each chunk
    allocates its scratch once. ``nthreads``: numba.get_num_threads() of the caller.
    """
    m = blocks.shape[0]
    n = block + 1
    inv = 1.0 / gcell
    nch = min(m, 16 * nthreads)
    for c in prange(nch):
        big, cells = 1, 2
        for b in range(c, m, nch):
            i0 = blocks[b, 0] * block
            for k in range(n):
                for j in range(n):
                    y = lo[1] + dx * (blocks[b, 1] * block + j)
                    z = lo[2] + dx * (blocks[b, 2] * block + k)
                    q, g = row_size(i0, n, lo[0], dx, y, z, cell_start, gorigin, inv, gdims)
                    big = max(big, q)
                    cells = max(cells, g)
        qx = np.empty(big)
        qy = np.empty(big)
        qz = np.empty(big)
        qyz = np.empty(big)
        gstart = np.empty(cells, dtype=np.int64)
        buf = np.empty(13)
        for b in range(c, m, nch):
            i0 = blocks[b, 0] * block
            for k in range(n):
                for j in range(n):
                    y = lo[1] + dx * (blocks[b, 1] * block + j)
                    z = lo[2] + dx * (blocks[b, 2] * block + k)
                    node_row(i0, n, lo[0], dx, y, z, px, py, pz, cell_start, gorigin, inv,
                             gdims, ir, radius, iso, t_low, t_high, correct, outside, tiny, qx,
                             qy, qz, qyz, gstart, buf, phi[b, :, j, k])
    return phi


@njit(cache=True, parallel=True)
def sign_change(phi):
    """Per block: whether its nodes have both signs (only those can hold triangles)."""
    m = phi.shape[0]
    out = np.zeros(m, dtype=np.bool_)
    for b in prange(m):
        neg = False
        pos = False
        for v in phi[b].ravel():
            if v < 0.0:
                neg = True
            else:
                pos = True
            if neg and pos:
                out[b] = True
                break
    return out


def active_blocks(ps, lo, dx, ir, nb, block=BLOCK):
    """(M, 3) int64 indices of the active blocks, x fastest."""
    if np.any(np.asarray(nb) * block >= MAX_NODES):
        raise ValueError(f"the node lattice would have {np.asarray(nb) * block} nodes a side, "
                         f"more than {MAX_NODES}: use a coarser grid spacing")
    active = np.zeros(tuple(int(v) for v in nb), dtype=np.bool_)
    mark_active(ps[0], ps[1], ps[2], np.asarray(lo, dtype=np.float64), dx, ir, block,
                np.asarray(nb, dtype=np.int64), active)
    return np.ascontiguousarray(np.argwhere(active.transpose(2, 1, 0))[:, ::-1], dtype=np.int64)


# a tiling of at most TILE^3 blocks keeps skimage's float32 vertex coordinates below
# 17 * 30 = 510 nodes, where their rounding (3e-5) is far below the smallest distance of a
# vertex from a node (about NODE_GAP / 4 = 5e-4 of an edge)
TILE = 30


def _tiles(count):
    k = max(1, math.ceil(count ** (1.0 / 3.0) - 1e-9))
    ky = k
    kz = max(1, math.ceil(count / (k * ky)))
    return k, ky, kz


def _edges(verts, n, kx, ky):
    """Tile, local lattice edge (base node and axis) and local coordinates (float64) of
    each float32 marching-cubes vertex.

    A vertex lies on one edge: two coordinates are node indices and the third is a node
    index plus a fraction in (0, 1), kept away from 0 and 1 by NODE_GAP.
    """
    c = verts.astype(np.float64)
    tile = np.floor((c + 0.5) / n).astype(np.int64)
    local = c - n * tile
    near = np.rint(local)
    axis = np.argmax(np.abs(local - near), axis=1)
    base = near.astype(np.int64)
    rows = np.arange(len(c))
    base[rows, axis] = np.floor(local[rows, axis]).astype(np.int64)
    which = tile[:, 0] + kx * (tile[:, 1] + ky * tile[:, 2])
    return which, base, axis, local


def block_mesh(phi, blocks, level=0.0, block=BLOCK):
    """Marching cubes over the blocks with a sign change.

    Returns vertices (V, 3) float64 in global node units and faces (F, 3) int64, with
    outward winding. Vertex positions are recomputed in float64 from the two node values
    of their edge, so copies from neighbouring blocks coincide exactly and are merged.
    """
    surf = np.flatnonzero(sign_change(phi))
    verts_all, keys_all, faces_all, nv = [], [], [], 0
    for start in range(0, len(surf), TILE ** 3):
        part = surf[start:start + TILE ** 3]
        v, k, f = _mesh_tiles(phi, blocks, part, level, block)
        k = np.where(k < 0, k - nv, k)  # inner vertices' ids unique over all calls
        verts_all.append(v)
        keys_all.append(k)
        faces_all.append(f + nv)
        nv += len(v)
    if nv == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    verts = np.concatenate(verts_all)
    keys = np.concatenate(keys_all)
    faces = np.concatenate(faces_all)
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return verts[first], inverse.ravel()[faces]


def _mesh_tiles(phi, blocks, part, level, block):
    from skimage.measure import marching_cubes

    n = block + 1
    kx, ky, kz = _tiles(len(part))
    stack = np.full((kx * n, ky * n, kz * n), np.inf)
    stack[:] = np.abs(phi).max() + 1.0  # outside everywhere the tiling has no block
    for m, b in enumerate(part):
        tx, ty, tz = m % kx, (m // kx) % ky, m // (kx * ky)
        stack[tx * n:(tx + 1) * n, ty * n:(ty + 1) * n, tz * n:(tz + 1) * n] = phi[b]
    mask = np.ones(stack.shape, dtype=np.bool_)
    # cubes from one tile's last layer into the next tile; skimage's mask selects a cube
    # by its upper corner (measured: masking node (2,2,2) removes the cube (1..2)^3)
    mask[n::n] = False
    mask[:, n::n] = False
    mask[:, :, n::n] = False
    verts, faces, _, _ = marching_cubes(stack, level=level, gradient_direction="descent",
                                        allow_degenerate=False, mask=mask)
    if len(faces) == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64), np.zeros((0, 3), dtype=np.int64)
    which, base, axis, local = _edges(verts, n, kx, ky)
    b = part[which]
    rows = np.arange(len(b))
    step = np.zeros_like(base)
    step[rows, axis] = 1
    pa = phi[b, base[:, 0], base[:, 1], base[:, 2]]
    far = base + step
    pb = phi[b, far[:, 0], far[:, 1], far[:, 2]]
    # Lewiner's marching cubes adds a vertex inside the cube for some ambiguous cases
    # (measured on full-scale frames where phi is ~1e-4 dx over a cube): such a vertex
    # lies on no edge (two or three fractional coordinates, or no sign change on the
    # edge guessed): it keeps skimage's position and is its own vertex
    frac = np.sort(np.abs(local - np.rint(local)), axis=1)
    inner = (frac[:, 1] > 1e-3) | ((pa - level) * (pb - level) > 0)
    t = np.where(inner, 0.0, (level - pa) / np.where(inner, 1.0, pb - pa))
    gbase = base + blocks[b] * block
    coords = gbase.astype(np.float64)
    coords[rows, axis] += t
    coords[inner] = local[inner] + blocks[b[inner]] * block
    # the edge's global id from its base node and axis (MAX_NODES a side keeps it in int64);
    # inner vertices get ids below 0, one each (block_mesh keeps them apart across calls)
    key = ((gbase[:, 2] << 20 | gbase[:, 1]) << 20 | gbase[:, 0]) * 3 + axis
    key[inner] = -1 - rows[inner]
    return coords, key, faces.astype(np.int64)
