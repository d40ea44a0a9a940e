"""Rigid bodies inside the corotated elastic solve (sim/solids/corotated.py). A rigid
body bonded to an elastic one joins the solve as six unknowns, its velocity V
and turn rate W, held in its particles' rows as the rigid field V + W x r (r = x - c).
J^T u = (sum u, sum r x u) of a field over a body's rows; M_b, I_b its mass and inertia
(all of its particles, about its centre of mass c). The solve's field on those rows is
always rigid; a force field there is replaced by the representative m (V' + W' x r) of
its J^T (the only part a rigid field sees), so that the residual's norm means what it
does on the other rows.
"""

from numba import njit, prange

from ..linalg import sym3_adjugate


@njit(cache=True)
def rigid_frames(rows, where, x, mass, lab, sums):
    """Per body of the rows (``lab`` per pid: its index, -1 none): sums[b] = M, c (3), the
    inertia about c (6: xx, xy, xz, yy, yz, zz) and its inverse (6; 0 for a lone
    particle; a line of particles is regularised along itself, where no torque acts)."""
    nb = sums.shape[0]
    for b in range(nb):
        for q in range(16):
            sums[b, q] = 0.0
    for e in range(rows.shape[0]):
        k = rows[e]
        b = lab[k]
        i = where[k]
        sums[b, 0] += mass[k]
        for c in range(3):
            sums[b, 1 + c] += mass[k] * x[c, i]
    for b in range(nb):
        for c in range(3):
            sums[b, 1 + c] /= sums[b, 0]
    for e in range(rows.shape[0]):
        k = rows[e]
        b = lab[k]
        i = where[k]
        m = mass[k]
        r0, r1, r2 = x[0, i] - sums[b, 1], x[1, i] - sums[b, 2], x[2, i] - sums[b, 3]
        sums[b, 4] += m * (r1 * r1 + r2 * r2)
        sums[b, 5] -= m * r0 * r1
        sums[b, 6] -= m * r0 * r2
        sums[b, 7] += m * (r0 * r0 + r2 * r2)
        sums[b, 8] -= m * r1 * r2
        sums[b, 9] += m * (r0 * r0 + r1 * r1)
    for b in range(nb):
        tr = sums[b, 4] + sums[b, 7] + sums[b, 9]
        if tr <= 0.0:
            continue  # a lone particle: no turn
        eps = 1e-9 * tr
        i00, i01, i02 = sums[b, 4] + eps, sums[b, 5], sums[b, 6]
        i11, i12, i22 = sums[b, 7] + eps, sums[b, 8], sums[b, 9] + eps
        a00, a01, a02, a11, a12, a22, det = sym3_adjugate(i00, i01, i02, i11, i12, i22)
        sums[b, 10], sums[b, 11], sums[b, 12] = a00 / det, a01 / det, a02 / det
        sums[b, 13], sums[b, 14], sums[b, 15] = a11 / det, a12 / det, a22 / det


@njit(cache=True)
def rigid_project(rows, where, x, lab, sums, mass, u, weigh, acc, out):
    """out = (m if ``weigh``) (V + W x r) on the rows, (V, W) = (J^T u / M_b, I_b^-1 of the
    torque of u): the rigid field of the force field u (the preconditioner, weigh False;
    the representative, weigh True). ``acc`` (B, 6) scratch; u may be out."""
    nb = sums.shape[0]
    for b in range(nb):
        for q in range(6):
            acc[b, q] = 0.0
    for e in range(rows.shape[0]):
        k = rows[e]
        b = lab[k]
        i = where[k]
        r0, r1, r2 = x[0, i] - sums[b, 1], x[1, i] - sums[b, 2], x[2, i] - sums[b, 3]
        u0, u1, u2 = u[0, k], u[1, k], u[2, k]
        acc[b, 0] += u0
        acc[b, 1] += u1
        acc[b, 2] += u2
        acc[b, 3] += r1 * u2 - r2 * u1
        acc[b, 4] += r2 * u0 - r0 * u2
        acc[b, 5] += r0 * u1 - r1 * u0
    for b in range(nb):
        t0, t1, t2 = acc[b, 3], acc[b, 4], acc[b, 5]
        for c in range(3):
            acc[b, c] /= sums[b, 0]
        acc[b, 3] = sums[b, 10] * t0 + sums[b, 11] * t1 + sums[b, 12] * t2
        acc[b, 4] = sums[b, 11] * t0 + sums[b, 13] * t1 + sums[b, 14] * t2
        acc[b, 5] = sums[b, 12] * t0 + sums[b, 14] * t1 + sums[b, 15] * t2
    for e in range(rows.shape[0]):
        k = rows[e]
        b = lab[k]
        i = where[k]
        r0, r1, r2 = x[0, i] - sums[b, 1], x[1, i] - sums[b, 2], x[2, i] - sums[b, 3]
        w0, w1, w2 = acc[b, 3], acc[b, 4], acc[b, 5]
        s = mass[k] if weigh else 1.0
        out[0, k] = s * (acc[b, 0] + w1 * r2 - w2 * r1)
        out[1, k] = s * (acc[b, 1] + w2 * r0 - w0 * r2)
        out[2, k] = s * (acc[b, 2] + w0 * r1 - w1 * r0)


@njit(cache=True)
def rigid_predict(rows, where, x, v, a, dt, lab, sums, mass, acc, momenta, vstar, xt):
    """v* = the rigid field of the momenta m (v + dt a) of each body's particles (its
    velocity and turn rate after the step's known forces), x~ = x + dt v*, on the rows
    (``momenta`` (3, N by pid) scratch)."""
    for e in range(rows.shape[0]):
        k = rows[e]
        i = where[k]
        for c in range(3):
            momenta[c, k] = mass[k] * (v[c, i] + dt * a[c, i])
    rigid_project(rows, where, x, lab, sums, mass, momenta, False, acc, vstar)
    # momenta are m-weighted: J^T of them over M_b and I_b is the body's motion
    for e in range(rows.shape[0]):
        k = rows[e]
        i = where[k]
        for c in range(3):
            xt[c, k] = x[c, i] + dt * vstar[c, k]


@njit(cache=True, parallel=True)
def rigid_rows_apply(rows, mass, w, kw, out):
    """out = M w - kw on the rigid rows (kw: the force increments, 0 off the receivers)."""
    for e in prange(rows.shape[0]):
        k = rows[e]
        for c in range(3):
            out[c, k] = mass[k] * w[c, k] - kw[c, k]


@njit(cache=True, parallel=True)
def rigid_load(rows, f, kf, dt, r):
    """r = dt f + kf on the rigid rows (0 off the receivers: f and kf are)."""
    for e in prange(rows.shape[0]):
        k = rows[e]
        for c in range(3):
            r[c, k] = dt * f[c, k] + kf[c, k]
