"""Implicit contact of elastic bodies (with implicit elasticity, solvers/dfsph.py): the
stiffness of the equation of state's contact pressure between elastic particles and
walls or other bodies, taken into the backward-Euler elastic solve
(sim/solids/implicit_elastic.py), so that the contact speed sqrt(k) no longer bounds the step.

The contact force on a body particle i (incompressible.non_pressure) is
f_i = -sum_{j in C_i} (pd_i + pd_j) grad W_ij - 2 pd_i G_i, C_i the particles of other
bodies within h, G_i = sum_walls grad W_ib, pd = k (m delta - rho0) / delta^2 while
compressed. With s_i = kappa_i d(delta_i), kappa_i = k_i m_i / delta_i^2 (0 while not
compressed) and the number-density change d(delta_i) = sum_{j in C_i} grad W_ij .
(dx_i - dx_j) + G_i . dx_i, its change is df_i = -(sum_C grad W_ij + 2 G_i) s_i -
sum_C grad W_ij s_j (the kernel's curvature left out). We take it as -D^T kappa D dx,
with D the map from displacements to density changes above and the walls' term
counted sqrt(2) times on both sides, so that it is exact along G, symmetric and
positive semi-definite, and each pair of bodies exchanges equal and opposite forces
(momentum is conserved; only walls take momentum out). Partners that do not move on
their own (rigid bodies, held particles) count as walls of weight 1 (their own reaction
stays explicit). Only elastic particles that move on their own and are compressed or
touch a compressed one enter: a short list, made once per step.
"""

import math

import numpy as np
from numba import njit, prange

from ..registry import SCRATCH, SOLVER

WALL = math.sqrt(2.0)


@njit(cache=True, parallel=True)
def _count(off, end, nbr, body, free, count):
    for i in prange(body.shape[0]):
        c = 0
        if free[i]:
            bi = body[i]
            for k in range(np.uint64(off[i]), np.uint64(end[i])):
                j = nbr[k]
                if free[j] and body[j] != bi:
                    c += 1
        count[i] = c


@njit(cache=True, parallel=True)
def _fill(off, end, nbr, grad, boff, bend, bgrad, body, free, solve, coff, cnbr, cgrad, gw):
    """Contact pairs with free elastic partners of other bodies (row i: cnbr, cgrad)
    and gw (3, N): sqrt(2) G_i plus the gradients towards partners that do not move on
    their own (bodies that are no unknowns of the solves, not liquid)."""
    for i in prange(body.shape[0]):
        g0 = g1 = g2 = 0.0
        if free[i]:
            bi = body[i]
            c = coff[i]
            for k in range(np.uint64(off[i]), np.uint64(end[i])):
                j = nbr[k]
                if body[j] == bi:
                    continue
                if free[j]:
                    cnbr[c] = j
                    cgrad[0, c] = grad[0, k]
                    cgrad[1, c] = grad[1, k]
                    cgrad[2, c] = grad[2, k]
                    c += 1
                elif body[j] >= 0 and not solve[j]:
                    g0 += grad[0, k]
                    g1 += grad[1, k]
                    g2 += grad[2, k]
            for k in range(np.uint64(boff[i]), np.uint64(bend[i])):
                g0 += WALL * bgrad[0, k]
                g1 += WALL * bgrad[1, k]
                g2 += WALL * bgrad[2, k]
        gw[0, i], gw[1, i], gw[2, i] = g0, g1, g2


@njit(cache=True, parallel=True)
def _kappa(free, pd, delta, mass, material, gas_constant, kappa):
    for i in prange(free.shape[0]):
        kappa[i] = (gas_constant[material[i]] * mass[i] / (delta[i] * delta[i])
                    if free[i] and pd[i] > 0.0 else 0.0)


@njit(cache=True, parallel=True)
def _density_change(coff, cnbr, cgrad, gw, kappa, pid, w, s):
    """s_i = kappa_i (D w)_i (w by pid, s by solver index)."""
    for i in prange(kappa.shape[0]):
        if kappa[i] == 0.0:
            s[i] = 0.0
            continue
        p = pid[i]
        wi0, wi1, wi2 = w[0, p], w[1, p], w[2, p]
        d = gw[0, i] * wi0 + gw[1, i] * wi1 + gw[2, i] * wi2
        for c in range(coff[i], coff[i + 1]):
            q = pid[cnbr[c]]
            d += (cgrad[0, c] * (wi0 - w[0, q]) + cgrad[1, c] * (wi1 - w[1, q])
                  + cgrad[2, c] * (wi2 - w[2, q]))
        s[i] = kappa[i] * d


@njit(cache=True, parallel=True)
def _spread(coff, cnbr, cgrad, gw, s, pid, a, out):
    """out[:, pid] -= a (D^T s)_i: (D^T s)_i = s_i (gw_i + sum_C grad W_ij) + sum_C
    grad W_ij s_j (grad W_ij = -grad W_ji)."""
    for i in prange(s.shape[0]):
        n = coff[i + 1] - coff[i]
        if s[i] == 0.0 and n == 0:
            continue
        si = s[i]
        f0 = si * gw[0, i]
        f1 = si * gw[1, i]
        f2 = si * gw[2, i]
        for c in range(coff[i], coff[i + 1]):
            t = si + s[cnbr[c]]
            f0 += t * cgrad[0, c]
            f1 += t * cgrad[1, c]
            f2 += t * cgrad[2, c]
        p = pid[i]
        out[0, p] -= a * f0
        out[1, p] -= a * f1
        out[2, p] -= a * f2


@njit(cache=True, parallel=True)
def _diagonal(coff, cnbr, cgrad, gw, kappa, pid, a, inv_diag):
    """inv_diag[pid] = 1 / (1 / inv_diag + a d_i), d_i = kappa_i |gw_i + sum_C grad|^2 +
    sum_C kappa_j |grad W_ij|^2: the diagonal of a D^T kappa D (its 3x3 block's trace /
    3 would be smaller; the largest entry is what a Jacobi step must not overshoot)."""
    for i in prange(kappa.shape[0]):
        n = coff[i + 1] - coff[i]
        if kappa[i] == 0.0 and n == 0:
            continue
        g0, g1, g2 = gw[0, i], gw[1, i], gw[2, i]
        other = 0.0
        for c in range(coff[i], coff[i + 1]):
            g0 += cgrad[0, c]
            g1 += cgrad[1, c]
            g2 += cgrad[2, c]
            other += kappa[cnbr[c]] * (cgrad[0, c] ** 2 + cgrad[1, c] ** 2 + cgrad[2, c] ** 2)
        d = kappa[i] * (g0 * g0 + g1 * g1 + g2 * g2) + other
        p = pid[i]
        if d > 0.0 and inv_diag[p] > 0.0:
            inv_diag[p] = 1.0 / (1.0 / inv_diag[p] + a * d)


class ImplicitContact:
    """The contact stiffness of one step, by solver index; its product with a velocity
    field by pid (the elastic solve's order)."""

    # per-particle arrays (sim/registry.py): built every step from the pair list
    PARTICLE_ARRAYS = {k: (SOLVER, SCRATCH) for k in ("count", "gw", "kappa", "s", "free",
                                                       "pid")}

    def __init__(self, n):
        self.count = np.zeros(n, dtype=np.int64)
        self.coff = np.zeros(n + 1, dtype=np.int64)
        self.cnbr = np.zeros(0, dtype=np.int64)
        self.cgrad = np.zeros((3, 0))
        self.gw = np.zeros((3, n))
        self.kappa = np.zeros(n)
        self.s = np.zeros(n)
        self.free = np.zeros(n, dtype=np.bool_)
        self.pid = None

    def build(self, state, nl, solve, gas_constant, elastic_code):
        """From the step's pair list: which particles are free elastic ones, their
        compression stiffness kappa, their contact pairs and wall gradients."""
        st = state
        np.equal(st.phase, elastic_code, out=self.free)
        self.free &= st.movable
        self.free &= ~st.waiting
        _kappa(self.free, st.pd, st.delta, st.mass, st.material, gas_constant, self.kappa)
        _count(nl.off, nl.end, nl.nbr, st.body_id, self.free, self.count)
        np.cumsum(self.count, out=self.coff[1:])
        m = int(self.coff[-1])
        if m > len(self.cnbr):  # grows only
            self.cnbr = np.zeros(2 * m, dtype=np.int64)
            self.cgrad = np.zeros((3, 2 * m))
        _fill(nl.off, nl.end, nl.nbr, nl.grad, nl.boff, nl.bend, nl.bgrad, st.body_id,
              self.free, solve, self.coff, self.cnbr, self.cgrad, self.gw)
        self.pid = st.pid

    def increment(self, w, a, out):
        """out -= a D^T kappa D w (w, out by pid; a = dt^2)."""
        _density_change(self.coff, self.cnbr, self.cgrad, self.gw, self.kappa, self.pid, w,
                        self.s)
        _spread(self.coff, self.cnbr, self.cgrad, self.gw, self.s, self.pid, a, out)

    def diagonal(self, a, inv_diag):
        _diagonal(self.coff, self.cnbr, self.cgrad, self.gw, self.kappa, self.pid, a,
                  inv_diag)
