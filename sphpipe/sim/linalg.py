"""Jacobi-preconditioned conjugate gradients on (3, N) fields: the one CG loop of the
implicit solves (sim/solids/implicit_elastic.py, sim/fluid/viscosity.py). Each solve supplies its
operator (a callable ``apply(p, q)``: q = A p, running its own Numba kernels), the
inverse of its diagonal and the residual of its first guess; :class:`CG` owns the
iteration's vectors and does the rest with the vector kernels below.

Two ways to read a (3, N) field, each one solve's (``per_component``):

- one system in 3N unknowns (implicit elasticity): one step size per iteration from
  the sums over all components; the solve ends when |r| <= tolerance |ref|, and a step
  with p.Ap <= 0 ends it too;
- three systems of one matrix, one per component (implicit viscosity): step sizes per
  component (0 for a component with p.Ap <= 0); the solve ends when |r_k| <=
  tolerance |ref_k| for every component k.

``ref`` is a field the caller names (the system's right-hand side, or a load), and with
``against_first`` the reference is the larger of |ref| and the first residual's norm.
The first test comes before any iteration (a first guess within the tolerance takes
none); ``iterations`` counts the updates of x.

A solve runs over ``rows``: an index array (the receivers by pid, say), or an int N for
all rows 0..N-1 in order (contiguous loops, which vectorise: for fields that are zero off
the unknowns). Dot products are summed in fixed chunks (:data:`CHUNKS`) over the rows,
so that they do not depend on the number of threads; the update of x and r and the
preconditioner each return the dot product that follows them (one pass, not two).
"""

import math

import numpy as np
from numba import njit, prange, types
from numba.extending import overload

from .registry import ANY, SCRATCH

CHUNKS = 256  # the dot products' fixed chunks


# ``rows``, the rows a solve runs over: an int64 index array (by pid, say), or an int N
# for every row 0..N-1, in order (contiguous: the loops vectorise). Chosen at compile time.
def _count(rows):
    pass


@overload(_count, inline="always")
def _count_impl(rows):
    if isinstance(rows, types.Integer):
        return lambda rows: rows
    return lambda rows: rows.shape[0]


def _row(rows, e):
    pass


@overload(_row, inline="always")
def _row_impl(rows, e):
    if isinstance(rows, types.Integer):
        return lambda rows, e: e
    return lambda rows, e: rows[e]


@njit(cache=True, inline="always")
def _total(part, out):
    """out[k] = sum_c part[k, c], in chunk order."""
    for k in range(3):
        out[k] = 0.0
    for c in range(part.shape[1]):
        for k in range(3):
            out[k] += part[k, c]


@njit(cache=True, parallel=True)
def dots(rows, a, b, part, out):
    """out[k] = sum over ``rows`` of a[k, i] b[k, i] per component k of two (3, N) fields,
    summed in the fixed chunks of ``part`` (3, C)."""
    n = _count(rows)
    nc = part.shape[1]
    for c in prange(nc):
        s0 = s1 = s2 = 0.0
        for e in range(c * n // nc, (c + 1) * n // nc):
            i = _row(rows, e)
            s0 += a[0, i] * b[0, i]
            s1 += a[1, i] * b[1, i]
            s2 += a[2, i] * b[2, i]
        part[0, c], part[1, c], part[2, c] = s0, s1, s2
    _total(part, out)


@njit(cache=True, parallel=True)
def update(rows, alpha, p, q, x, r, part, rr):
    """x += alpha_k p and r -= alpha_k q per component k (alpha: (3,)) on ``rows``; rr =
    the new r.r per component (chunked as :func:`dots`)."""
    n = _count(rows)
    nc = part.shape[1]
    a0, a1, a2 = alpha[0], alpha[1], alpha[2]
    for c in prange(nc):
        s0 = s1 = s2 = 0.0
        for e in range(c * n // nc, (c + 1) * n // nc):
            i = _row(rows, e)
            x[0, i] += a0 * p[0, i]
            x[1, i] += a1 * p[1, i]
            x[2, i] += a2 * p[2, i]
            r0 = r[0, i] - a0 * q[0, i]
            r1 = r[1, i] - a1 * q[1, i]
            r2 = r[2, i] - a2 * q[2, i]
            r[0, i], r[1, i], r[2, i] = r0, r1, r2
            s0 += r0 * r0
            s1 += r1 * r1
            s2 += r2 * r2
        part[0, c], part[1, c], part[2, c] = s0, s1, s2
    _total(part, rr)


@njit(cache=True, parallel=True)
def axpy(rows, alpha, x, y):
    """y += alpha_k x per component k (alpha: (3,)) on ``rows``."""
    for e in prange(_count(rows)):
        i = _row(rows, e)
        for k in range(3):
            y[k, i] += alpha[k] * x[k, i]


@njit(cache=True, parallel=True)
def precondition(rows, inv_diag, r, z, part, rz):
    """z = inv_diag r on ``rows`` (Jacobi: inv_diag (N,), 1 / the diagonal, 0 on rows that
    are no unknown) and rz = r.z per component (chunked as :func:`dots`)."""
    n = _count(rows)
    nc = part.shape[1]
    for c in prange(nc):
        s0 = s1 = s2 = 0.0
        for e in range(c * n // nc, (c + 1) * n // nc):
            i = _row(rows, e)
            d = inv_diag[i]
            z0 = d * r[0, i]
            z1 = d * r[1, i]
            z2 = d * r[2, i]
            z[0, i], z[1, i], z[2, i] = z0, z1, z2
            s0 += r[0, i] * z0
            s1 += r[1, i] * z1
            s2 += r[2, i] * z2
        part[0, c], part[1, c], part[2, c] = s0, s1, s2
    _total(part, rz)


@njit(cache=True, parallel=True)
def search_update(rows, beta, z, p):
    """p = z + beta_k p per component k on ``rows``."""
    for e in prange(_count(rows)):
        i = _row(rows, e)
        for k in range(3):
            p[k, i] = z[k, i] + beta[k] * p[k, i]


@njit(cache=True)
def ratios(num, den, per_component, out):
    """out = num / den, per component (0 where den_k <= 0) or, for one system, the ratio
    of the sums in every component (0 where that sum <= 0). Returns whether the (summed)
    denominator is positive; per component, True."""
    if per_component:
        for k in range(3):
            out[k] = num[k] / den[k] if den[k] > 0.0 else 0.0
        return True
    d = den[0] + den[1] + den[2]
    s = (num[0] + num[1] + num[2]) / d if d > 0.0 else 0.0
    for k in range(3):
        out[k] = s
    return d > 0.0


class CG:
    """The iteration's vectors over N particles and the stopping rule of one solve (see
    the module). The caller writes the first guess's residual into ``r`` and calls
    :meth:`solve`; ``iterations`` and ``residual`` (relative, the largest component's
    where per component) describe the last solve."""

    # per-particle arrays (sim/registry.py): one solve's vectors, in its caller's order
    PARTICLE_ARRAYS = {k: (ANY, SCRATCH) for k in ("r", "z", "p", "q")}

    def __init__(self, n, tolerance, max_iterations, per_component=False,
                 against_first=False):
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        self.per_component = bool(per_component)
        self.against_first = bool(against_first)
        z3 = lambda: np.zeros((3, n))  # noqa: E731
        self.r, self.z, self.p, self.q = z3(), z3(), z3(), z3()
        self.part = np.zeros((3, CHUNKS))
        self.rr, self.rz, self.rz_new, self.pq = (np.zeros(3) for _ in range(4))
        self.ref2, self.goal = np.zeros(3), np.zeros(3)
        self.alpha, self.beta = np.zeros(3), np.zeros(3)
        self.ref = 0.0
        self.iterations = 0
        self.residual = 0.0

    def _reference(self, rows, ref):
        """The reference norms from ``ref`` (and the first residual, in self.rr)."""
        dots(rows, ref, ref, self.part, self.ref2)
        b2, r2 = self.ref2, self.rr
        if self.per_component:
            if self.against_first:
                np.maximum(b2, r2, out=b2)
            np.multiply(self.tolerance ** 2, b2, out=self.goal)
        else:
            s = b2[0] + b2[1] + b2[2]
            if self.against_first:
                s = max(s, r2[0] + r2[1] + r2[2])
            self.ref = math.sqrt(s)

    def _done(self):
        rr = self.rr
        if self.per_component:
            return bool((rr <= self.goal).all())
        return not math.sqrt(rr[0] + rr[1] + rr[2]) > self.tolerance * self.ref

    def _residual(self):
        rr, b2 = self.rr, self.ref2
        if self.per_component:
            return math.sqrt(max(rr[k] / (b2[k] if b2[k] > 0.0 else 1.0) for k in range(3)))
        res = math.sqrt(rr[0] + rr[1] + rr[2])
        return res / self.ref if self.ref > 0.0 else 0.0

    def _precondition(self, rows, inv_diag, out):
        """z = P^-1 r and out = r.z: Jacobi for an array ``inv_diag``, else the callable
        ``inv_diag(r, z)`` (an SPD approximate inverse: a sparse factor, say)."""
        if callable(inv_diag):
            inv_diag(self.r, self.z)
            dots(rows, self.r, self.z, self.part, out)
        else:
            precondition(rows, inv_diag, self.r, self.z, self.part, out)

    def solve(self, apply, rows, inv_diag, ref, x, follow=()):
        """Iterate x towards A x = b from the residual b - A x in ``self.r`` (on ``rows``),
        ``apply(p, q)`` writing q = A p and ``inv_diag`` the preconditioner (the inverse
        diagonal, Jacobi, or a callable writing z = P^-1 r: :meth:`_precondition`).
        ``follow``: pairs (u, w) of fields with w += alpha u at each update of x (a field
        the operator leaves beside q, e.g. a force that follows x linearly). Returns the
        iterations."""
        r, z, p, q, part = self.r, self.z, self.p, self.q, self.part
        pc = self.per_component
        dots(rows, r, r, part, self.rr)
        self._reference(rows, ref)
        it = 0
        if not self._done():
            self._precondition(rows, inv_diag, self.rz)
            p[:] = z
            while it < self.max_iterations:
                apply(p, q)
                dots(rows, p, q, part, self.pq)
                if not ratios(self.rz, self.pq, pc, self.alpha):
                    break  # one system: p is no descent direction
                for u, w in follow:
                    axpy(rows, self.alpha, u, w)
                update(rows, self.alpha, p, q, x, r, part, self.rr)
                it += 1
                if self._done():
                    break
                self._precondition(rows, inv_diag, self.rz_new)
                ratios(self.rz_new, self.rz, pc, self.beta)
                search_update(rows, self.beta, z, p)
                self.rz, self.rz_new = self.rz_new, self.rz
        self.iterations = it
        self.residual = self._residual()
        return it


@njit(cache=True, inline="always")
def sym3_adjugate(m00, m01, m02, m11, m12, m22):
    """The adjugate (a00, a01, a02, a11, a12, a22) of the symmetric 3 x 3 matrix m and
    its determinant: m^-1 = adj(m) / det."""
    a00 = m11 * m22 - m12 * m12
    a01 = m02 * m12 - m01 * m22
    a02 = m01 * m12 - m02 * m11
    a11 = m00 * m22 - m02 * m02
    a12 = m01 * m02 - m00 * m12
    a22 = m00 * m11 - m01 * m01
    return a00, a01, a02, a11, a12, a22, m00 * a00 + m01 * a01 + m02 * a02
