"""The implicit surface of Solenthaler et al. 2007, §Surface Reconstruction, Eqs. 22-26.

Zhu & Bridson 2005 define phi(x) = |x - rbar(x)| - R with rbar(x) the kernel-weighted
centre of mass of the particles near x (Eq. 24). In concave regions and between near
but separate particles rbar moves much faster than x and the surface bulges across
the gap. The paper detects that with the largest eigenvalue EV_max of the Jacobian
J = d rbar / d x and shrinks the offset: phi(x) = |x - rbar(x)| - R f(EV_max), with
f = 1 below t_low, 0 above t_high, and the smoothstep gamma^3 - 3 gamma^2 + 3 gamma in
between, gamma = (t_high - EV_max) / (t_high - t_low) (Eqs. 25-26).

Which eigenvalue: J is not symmetric and its eigenvalues can be complex. We take the
largest eigenvalue of its symmetric part (J + J^T)/2. It is real, it is the largest
rate at which rbar moves along any direction (max over unit u of u . J u), it bounds
the real parts of J's eigenvalues from above, and it has a closed form, so it is cheap
and smooth in x (unlike "largest real part", which jumps where two eigenvalues meet).

Weights: w_j = (1 - |x - r_j|^2 / i_r^2)^3, the paper's density kernel (poly6) up to
its constant, which cancels in rbar; i_r is the influence radius. The Jacobian is
analytic: J_ab = sum_j (r_ja - rbar_a) dw_j/dx_b / sum_j w_j, with
dw_j/dx_b = -6 (1 - q_j)^2 (x - r_j)_b / i_r^2, q_j = |x - r_j|^2 / i_r^2.
"""

import math

import numpy as np
from numba import njit, prange

from ..grid import ROWS, neighbour_row


@njit(cache=True, inline="always")
def smooth_factor(ev, t_low, t_high):
    """f(EV_max) of Eqs. 25-26, in [0, 1]."""
    if ev <= t_low:
        return 1.0
    if ev >= t_high:
        return 0.0
    g = (t_high - ev) / (t_high - t_low)
    return g * g * g - 3.0 * g * g + 3.0 * g


@njit(cache=True, inline="always")
def sym_max_eigenvalue(a00, a01, a02, a11, a12, a22):
    """Largest eigenvalue of a real symmetric 3x3 matrix (closed form, Smith 1961)."""
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    if p1 <= 1e-30 * (1.0 + q * q):
        return max(a00, max(a11, a22))
    p2 = (a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2.0 * p1
    p = math.sqrt(p2 / 6.0)
    b00 = (a00 - q) / p
    b11 = (a11 - q) / p
    b22 = (a22 - q) / p
    b01 = a01 / p
    b02 = a02 / p
    b12 = a12 / p
    det = (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02)
           + b02 * (b01 * b12 - b11 * b02))
    r = min(max(det / 2.0, -1.0), 1.0)
    return q + 2.0 * p * math.cos(math.acos(r) / 3.0)


@njit(cache=True, inline="always")
def row_cells(y, z, x_first, x_last, gorigin, inv, gdims):
    """Particle-grid cells a row of nodes y, z, x in [x_first, x_last] can reach.

    Returns (cy, cz, c0, c1): the row's cell in y and z, and the x-cells c0..c1 that
    hold every particle within one cell (>= ir) of some node of the row.
    """
    cy = min(max(int(math.floor((y - gorigin[1]) * inv)), 0), gdims[1] - 1)
    cz = min(max(int(math.floor((z - gorigin[2]) * inv)), 0), gdims[2] - 1)
    c0 = min(max(int(math.floor((x_first - gorigin[0]) * inv)), 0), gdims[0] - 1)
    c1 = min(max(int(math.floor((x_last - gorigin[0]) * inv)), 0), gdims[0] - 1)
    return cy, cz, max(c0 - 1, 0), min(c1 + 1, gdims[0] - 1)


@njit(cache=True, inline="always")
def row_count(cy, cz, c0, c1, cell_start, gdims):
    """Number of particles in x-cells c0..c1 of the 3 x 3 cell rows around (cy, cz)."""
    nx, ny, nz = gdims[0], gdims[1], gdims[2]
    n = 0
    for zz in range(max(cz - 1, 0), min(cz + 2, nz)):
        for yy in range(max(cy - 1, 0), min(cy + 2, ny)):
            base = nx * (yy + ny * zz)
            n += cell_start[base + c1 + 1] - cell_start[base + c0]
    return n


@njit(cache=True, inline="always")
def gather_row(y, z, cy, cz, c0, c1, px, py, pz, cell_start, gdims, ir2, qx, qy, qz, qyz,
               gstart):
    """The candidates of a row of nodes at (y, z): particles of the 3 x 3 cell rows whose
    distance from the row's line is below ir, grouped by x-cell (group c - c0 is
    qx[gstart[c - c0]:gstart[c - c0 + 1]]). ``qyz`` gets their squared distance from the
    line. The order inside a group depends only on the particles, never on the row's
    extent, so a node shared by two blocks sums its particles in the same order in both.
    """
    nx, ny, nz = gdims[0], gdims[1], gdims[2]
    n = 0
    for c in range(c0, c1 + 1):
        gstart[c - c0] = n
        for zz in range(max(cz - 1, 0), min(cz + 2, nz)):
            for yy in range(max(cy - 1, 0), min(cy + 2, ny)):
                cell = c + nx * (yy + ny * zz)
                for j in range(cell_start[cell], cell_start[cell + 1]):
                    d1 = y - py[j]
                    d2 = z - pz[j]
                    dd = d1 * d1 + d2 * d2
                    if dd < ir2:
                        qx[n] = px[j]
                        qy[n] = py[j]
                        qz[n] = pz[j]
                        qyz[n] = dd
                        n += 1
    gstart[c1 - c0 + 1] = n
    return n


@njit(cache=True, inline="always")
def moments(x0, x1, x2, qx, qy, qz, qyz, a, e, ir2, out):
    """Sum of weights, rbar (3) and J (3x3, row-major) at (x0, x1, x2) from candidates a..e.

    ``out`` (13,) receives [sum w, rbar_0..2, J_00, J_01, ..., J_22]. Returns sum w.
    """
    sw = 0.0
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    # sums of dw/dx_b and of r_a dw/dx_b, for the Jacobian
    g0 = 0.0
    g1 = 0.0
    g2 = 0.0
    m00 = 0.0
    m01 = 0.0
    m02 = 0.0
    m10 = 0.0
    m11 = 0.0
    m12 = 0.0
    m20 = 0.0
    m21 = 0.0
    m22 = 0.0
    inv_ir2 = 1.0 / ir2
    for j in range(a, e):
        d0 = x0 - qx[j]
        q = (d0 * d0 + qyz[j]) * inv_ir2
        if q < 1.0:
            d1 = x1 - qy[j]
            d2 = x2 - qz[j]
            t = 1.0 - q
            w = t * t * t
            c = -6.0 * t * t * inv_ir2
            e0 = c * d0
            e1 = c * d1
            e2 = c * d2
            sw += w
            s0 += w * qx[j]
            s1 += w * qy[j]
            s2 += w * qz[j]
            g0 += e0
            g1 += e1
            g2 += e2
            m00 += qx[j] * e0
            m01 += qx[j] * e1
            m02 += qx[j] * e2
            m10 += qy[j] * e0
            m11 += qy[j] * e1
            m12 += qy[j] * e2
            m20 += qz[j] * e0
            m21 += qz[j] * e1
            m22 += qz[j] * e2
    out[0] = sw
    if sw <= 0.0:
        return 0.0
    r0 = s0 / sw
    r1 = s1 / sw
    r2 = s2 / sw
    out[1] = r0
    out[2] = r1
    out[3] = r2
    # J_ab = (sum r_a dw_b - rbar_a sum dw_b) / sum w
    out[4] = (m00 - r0 * g0) / sw
    out[5] = (m01 - r0 * g1) / sw
    out[6] = (m02 - r0 * g2) / sw
    out[7] = (m10 - r1 * g0) / sw
    out[8] = (m11 - r1 * g1) / sw
    out[9] = (m12 - r1 * g2) / sw
    out[10] = (m20 - r2 * g0) / sw
    out[11] = (m21 - r2 * g1) / sw
    out[12] = (m22 - r2 * g2) / sw
    return sw


# |phi| below NODE_GAP node spacings counts as +NODE_GAP dx: moves the surface by at
# most 0.001 particle spacings and keeps every marching-cubes vertex at least
# ~NODE_GAP / 4 of an edge away from its nodes
NODE_GAP = 2e-3


@njit(cache=True, inline="always")
def phi_from_moments(x, y, z, buf, radius, iso, t_low, t_high, correct, tiny):
    """phi (Eq. 26) - iso from the moments in ``buf``: its zero set is the surface phi =
    iso (SurfaceParams.iso); values in (-tiny, tiny) become +tiny."""
    f = 1.0
    if correct:
        ev = sym_max_eigenvalue(buf[4], 0.5 * (buf[5] + buf[7]), 0.5 * (buf[6] + buf[10]),
                                buf[8], 0.5 * (buf[9] + buf[11]), buf[12])
        f = smooth_factor(ev, t_low, t_high)
    d0 = x - buf[1]
    d1 = y - buf[2]
    d2 = z - buf[3]
    val = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - radius * f - iso
    # Where f = 0 (between near bodies) phi = |x - rbar| only touches zero; nodes at 0
    # or -1e-16 would make zero-volume slivers and false joins, so values within a hair
    # of zero count as outside. It also keeps marching-cubes vertices a little off the
    # nodes, so that blocks.py can tell from skimage's float32 vertices which edge each
    # lies on.
    return val if val <= -tiny else max(val, tiny)


@njit(cache=True, inline="always")
def node_row(i0, count, lo0, dx, y, z, px, py, pz, cell_start, gorigin, inv, gdims, ir,
             radius, iso, t_low, t_high, correct, outside, tiny, qx, qy, qz, qyz, gstart, buf,
             out):
    """phi - iso at the nodes x = lo0 + dx (i0 + i), i < count, of the row (y, z) -> out[i].

    The row's candidates are gathered once (gather_row) into the scratch arrays qx, qy,
    qz, qyz (at least row_count long) and gstart; then each node sums the three x-cells
    around it: about 75 candidates per node instead of 216 for a 27-cell search.
    ``buf`` (13,) scratch.
    """
    x_first = lo0 + dx * i0
    x_last = lo0 + dx * (i0 + count - 1)
    cy, cz, c0, c1 = row_cells(y, z, x_first, x_last, gorigin, inv, gdims)
    if gather_row(y, z, cy, cz, c0, c1, px, py, pz, cell_start, gdims, ir * ir, qx, qy, qz,
                  qyz, gstart) == 0:
        for i in range(count):
            out[i] = outside
        return
    for i in range(count):
        x = lo0 + dx * (i0 + i)
        cx = min(max(int(math.floor((x - gorigin[0]) * inv)), 0), gdims[0] - 1)
        a = gstart[max(cx - 1, c0) - c0]
        e = gstart[min(cx + 1, c1) - c0 + 1]
        if moments(x, y, z, qx, qy, qz, qyz, a, e, ir * ir, buf) <= 0.0:
            out[i] = outside
        else:
            out[i] = phi_from_moments(x, y, z, buf, radius, iso, t_low, t_high, correct, tiny)


@njit(cache=True, inline="always")
def row_size(i0, count, lo0, dx, y, z, cell_start, gorigin, inv, gdims):
    """(candidates, x-cells + 1): the scratch sizes node_row needs for this row."""
    cy, cz, c0, c1 = row_cells(y, z, lo0 + dx * i0, lo0 + dx * (i0 + count - 1), gorigin, inv,
                               gdims)
    return row_count(cy, cz, c0, c1, cell_start, gdims), c1 - c0 + 2


@njit(cache=True, parallel=True)
def evaluate_nodes(origin, dx, shape, px, py, pz, cell_start, gorigin, gcell, gdims, ir,
                   radius, iso, t_low, t_high, correct, outside, tiny, phi):
    """phi - iso on the nodes origin + dx (i, j, k) of a dense grid of ``shape`` nodes.

    Nodes with no particle within ir get ``outside``; ``tiny`` see phi_from_moments.
    ``correct`` False gives plain Zhu-Bridson (f = 1). ``phi`` is (nx, ny, nz) float64.
    The reference for the sparse blocks of blocks.py, which are what ``reconstruct`` uses.
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    inv = 1.0 / gcell
    for task in prange(ny * nz):
        j = task % ny
        k = task // ny
        y = origin[1] + dx * j
        z = origin[2] + dx * k
        m, g = row_size(0, nx, origin[0], dx, y, z, cell_start, gorigin, inv, gdims)
        node_row(0, nx, origin[0], dx, y, z, px, py, pz, cell_start, gorigin, inv, gdims, ir,
                 radius, iso, t_low, t_high, correct, outside, tiny, np.empty(m), np.empty(m),
                 np.empty(m), np.empty(m), np.empty(g, dtype=np.int64), np.empty(13),
                 phi[:, j, k])
    return phi


def jacobian_at(points, particles, ir):
    """rbar (M, 3), J (M, 3, 3) and EV_max (M,) at ``points`` (M, 3): a reference for tests."""
    from ..grid import Grid, SortedGrid

    particles = np.ascontiguousarray(particles, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64)
    lo = np.minimum(particles.min(axis=0), pts.min(axis=0)) - ir
    hi = np.maximum(particles.max(axis=0), pts.max(axis=0)) + ir
    g = Grid(lo, hi, ir)
    sg = SortedGrid(g, len(particles))
    pt = np.ascontiguousarray(particles.T)
    sg.sort(pt)
    ps = np.ascontiguousarray(pt[:, sg.order])
    return _jacobian_at(pts, ps[0], ps[1], ps[2], sg.cell_start, g.origin, g.cell, g.dims, ir)


@njit(cache=True)
def _jacobian_at(pts, px, py, pz, cell_start, gorigin, gcell, gdims, ir):
    m = pts.shape[0]
    rbar = np.zeros((m, 3))
    jac = np.zeros((m, 3, 3))
    ev = np.zeros(m)
    buf = np.empty(13)
    gstart = np.empty(4, dtype=np.int64)
    inv = 1.0 / gcell
    for n in range(m):
        x, y, z = pts[n, 0], pts[n, 1], pts[n, 2]
        cy, cz, c0, c1 = row_cells(y, z, x, x, gorigin, inv, gdims)
        k = row_count(cy, cz, c0, c1, cell_start, gdims)
        qx, qy, qz, qyz = np.empty(k), np.empty(k), np.empty(k), np.empty(k)
        k = gather_row(y, z, cy, cz, c0, c1, px, py, pz, cell_start, gdims, ir * ir, qx, qy,
                       qz, qyz, gstart)
        if moments(x, y, z, qx, qy, qz, qyz, 0, k, ir * ir, buf) > 0.0:
            rbar[n, 0], rbar[n, 1], rbar[n, 2] = buf[1], buf[2], buf[3]
            for a in range(3):
                for b in range(3):
                    jac[n, a, b] = buf[4 + 3 * a + b]
            ev[n] = sym_max_eigenvalue(buf[4], 0.5 * (buf[5] + buf[7]), 0.5 * (buf[6] + buf[10]),
                                       buf[8], 0.5 * (buf[9] + buf[11]), buf[12])
    return rbar, jac, ev


@njit(cache=True, parallel=True)
def nearest_and_weights(pts, px, py, pz, cell_start, gorigin, gcell, gdims, ir, fvals):
    """Nearest particle (sorted index) of each point and the poly6-weighted means of
    ``fvals`` (K, N); points with no particle within ir take the nearest's value,
    searching the 27 cells around them (and -1 if even those are empty)."""
    m = pts.shape[0]
    nk = fvals.shape[0]
    nearest = np.full(m, -1, dtype=np.int64)
    out = np.zeros((nk, m))
    inv = 1.0 / gcell
    ir2 = ir * ir
    for n in prange(m):
        x, y, z = pts[n, 0], pts[n, 1], pts[n, 2]
        cx = min(max(int(math.floor((x - gorigin[0]) * inv)), 0), gdims[0] - 1)
        cy = min(max(int(math.floor((y - gorigin[1]) * inv)), 0), gdims[1] - 1)
        cz = min(max(int(math.floor((z - gorigin[2]) * inv)), 0), gdims[2] - 1)
        best = 1e300
        sw = 0.0
        acc = np.zeros(nk)
        for row in range(ROWS):
            a, b = neighbour_row(cell_start, cx, cy, cz, gdims, row)
            for j in range(a, b):
                d2 = (x - px[j]) ** 2 + (y - py[j]) ** 2 + (z - pz[j]) ** 2
                if d2 < best:
                    best = d2
                    nearest[n] = j
                if d2 < ir2:
                    t = 1.0 - d2 / ir2
                    w = t * t * t
                    sw += w
                    for k in range(nk):
                        acc[k] += w * fvals[k, j]
        for k in range(nk):
            if sw > 0.0:
                out[k, n] = acc[k] / sw
            elif nearest[n] >= 0:
                out[k, n] = fvals[k, nearest[n]]
    return nearest, out
