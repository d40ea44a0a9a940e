"""Implicit viscosity for the incompressible solver: the viscosity force of Mueller et al.
2003 (Eq. 8, as fluid.forces and incompressible.non_pressure have it) taken backward in
time over the liquid, so a viscous melt (wax or chocolate at 2-5 Pa s) no longer bounds
the step by the explicit diffusion limit dt <= 0.125 s^2 / nu (the idea of Weiler et al.
2018, "A Physically Consistent Implicit Viscosity Solver for SPH Fluids", solved here
for the project's own pair Laplacian).

With c_ij = (mu_i + mu_j) / 2 V_i V_j lap W(r_ij) >= 0 (kernels.viscosity_lap) and the
walls' friction w_i = wall_friction mu_i v0 V_i sum_b lap W(r_ib), backward Euler for the
unknowns i (free liquid, the pressure solves' ``solve``) is

    (m_i / dt + sum_j c_ij + w_i) v_i' - sum_{j solve} c_ij v_j'
        = m_i / dt v_i* + sum_{j body} c_ij v_j,

with the bodies' velocities held during the solve. The matrix is symmetric positive
definite, so conjugate gradients (sim/linalg.py: Jacobi preconditioner, the three
components at once) solve it; it starts from v*. The result enters as pair forces
f_ij = c_ij (v_j' - v_i'), applied to both sides (v_i = v_i* + dt / m_i (sum_j f_ij - w_i v_i'),
each body particle takes -f_ij), so momentum is conserved to round-off however far the
iterations went, and the converged v' is the backward-Euler solution.
"""

import numpy as np
from numba import njit, prange

from ..kernels import viscosity_lap
from ..linalg import CG
from ..registry import SCRATCH, SOLVER


@njit(cache=True, inline="always")
def pair_coefficient(mu_i, mu_j, vol_i, vol_j):
    """mu_ij V_i V_j with mu_ij = (mu_i + mu_j) / 2 (Pa s m^6): the viscosity pair
    coefficient of Mueller 2003 Eq. 8 in the number-density form (fluid.py); times the
    kernel's Laplacian (kernels.viscosity_lap) it is c_ij, the pair force c_ij (v_j - v_i).
    The one place it is written: fluid.forces, incompressible.non_pressure and this
    module call it."""
    return 0.5 * (mu_i + mu_j) * vol_i * vol_j


@njit(cache=True, inline="always")
def wall_coefficient(wall_friction, mu_i, v0, vol_i):
    """wall_friction mu_i v0 V_i: the same for a (resting) wall particle of lattice volume
    v0, with the share ``wall_friction`` of the fluid's viscosity; times lap W it is w_ib."""
    return wall_friction * mu_i * v0 * vol_i


@njit(cache=True, parallel=True)
def pair_weights(x, off, end, nbr, boff, bend, bnbr, bx, vol, mu, solve, h, v0, wall_friction,
                 c, diag, wall):
    """c[k] for the pairs of every unknown's row, diag_i = sum_j c_ij + w_i and the walls'
    share w_i (0 for particles that are no unknown)."""
    for i in prange(solve.shape[0]):
        d = 0.0
        w = 0.0
        if solve[i]:
            xi, yi, zi = x[0, i], x[1, i], x[2, i]
            for k in range(np.uint64(off[i]), np.uint64(end[i])):
                j = nbr[k]
                d0, d1, d2 = xi - x[0, j], yi - x[1, j], zi - x[2, j]
                r = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                cij = pair_coefficient(mu[i], mu[j], vol[i], vol[j]) * viscosity_lap(r, h)
                c[k] = cij
                d += cij
            for k in range(np.uint64(boff[i]), np.uint64(bend[i])):
                j = bnbr[k]
                d0, d1, d2 = xi - bx[0, j], yi - bx[1, j], zi - bx[2, j]
                w += viscosity_lap(np.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)
            w *= wall_coefficient(wall_friction, mu[i], v0, vol[i])
        diag[i] = d + w
        wall[i] = w


@njit(cache=True, parallel=True)
def rhs(off, end, nbr, c, solve, mass, dt, v, b):
    """b_i = m_i / dt v_i* + sum_{j body} c_ij v_j for the unknowns (0 elsewhere)."""
    for i in prange(solve.shape[0]):
        b0 = b1 = b2 = 0.0
        if solve[i]:
            s = mass[i] / dt
            b0, b1, b2 = s * v[0, i], s * v[1, i], s * v[2, i]
            for k in range(np.uint64(off[i]), np.uint64(end[i])):
                j = nbr[k]
                if not solve[j]:
                    b0 += c[k] * v[0, j]
                    b1 += c[k] * v[1, j]
                    b2 += c[k] * v[2, j]
        b[0, i], b[1, i], b[2, i] = b0, b1, b2


@njit(cache=True, parallel=True)
def apply(off, end, nbr, c, solve, diag, mass, dt, p, out):
    """out = A p over the unknowns: (m_i / dt + diag_i) p_i - sum_{j solve} c_ij p_j."""
    for i in prange(solve.shape[0]):
        o0 = o1 = o2 = 0.0
        if solve[i]:
            s = mass[i] / dt + diag[i]
            o0, o1, o2 = s * p[0, i], s * p[1, i], s * p[2, i]
            for k in range(np.uint64(off[i]), np.uint64(end[i])):
                j = nbr[k]
                if solve[j]:
                    o0 -= c[k] * p[0, j]
                    o1 -= c[k] * p[1, j]
                    o2 -= c[k] * p[2, j]
        out[0, i], out[1, i], out[2, i] = o0, o1, o2


@njit(cache=True, parallel=True)
def jacobi(solve, diag, mass, dt, inv):
    """inv = 1 / (m_i / dt + diag_i) on the unknowns, 0 elsewhere (the preconditioner)."""
    for i in prange(solve.shape[0]):
        inv[i] = 1.0 / (mass[i] / dt + diag[i]) if solve[i] else 0.0


@njit(cache=True, parallel=True)
def start(solve, v, x):
    """x = v on the unknowns, 0 elsewhere (the first guess v*)."""
    for i in prange(solve.shape[0]):
        for k in range(3):
            x[k, i] = v[k, i] if solve[i] else 0.0


@njit(cache=True, parallel=True)
def settle(off, end, nbr, c, solve, wall, mass, dt, sol, v):
    """The pair forces of the solution on the unknowns: v_i = v_i* + dt / m_i
    (sum_j c_ij (v_j' - v_i') - w_i v_i'), with v_j' = v_j for bodies; ``sol`` holds v'
    on the unknowns (read), v holds v* (written for the unknowns)."""
    for i in prange(solve.shape[0]):
        if not solve[i]:
            continue
        u0, u1, u2 = sol[0, i], sol[1, i], sol[2, i]
        f0 = -wall[i] * u0
        f1 = -wall[i] * u1
        f2 = -wall[i] * u2
        for k in range(np.uint64(off[i]), np.uint64(end[i])):
            j = nbr[k]
            if solve[j]:
                w0, w1, w2 = sol[0, j], sol[1, j], sol[2, j]
            else:
                w0, w1, w2 = v[0, j], v[1, j], v[2, j]
            f0 += c[k] * (w0 - u0)
            f1 += c[k] * (w1 - u1)
            f2 += c[k] * (w2 - u2)
        s = dt / mass[i]
        v[0, i] += s * f0
        v[1, i] += s * f1
        v[2, i] += s * f2


@njit(cache=True, parallel=True)
def reaction(x, off, end, nbr, vol, mu, solve, h, mass, sol, v, acc):
    """acc_b = (1/m_b) sum_{i solve} c_bi (v_i' - v_b): the liquid's viscous pull on every
    particle b that is no unknown (0 for the unknowns), the opposite of what
    :func:`settle` gives the liquid, pair by pair."""
    for b in prange(solve.shape[0]):
        f0 = f1 = f2 = 0.0
        if not solve[b]:
            xb, yb, zb = x[0, b], x[1, b], x[2, b]
            for k in range(np.uint64(off[b]), np.uint64(end[b])):
                i = nbr[k]
                if solve[i]:
                    d0, d1, d2 = xb - x[0, i], yb - x[1, i], zb - x[2, i]
                    r = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                    cbi = pair_coefficient(mu[b], mu[i], vol[b], vol[i]) * viscosity_lap(r, h)
                    f0 += cbi * (sol[0, i] - v[0, b])
                    f1 += cbi * (sol[1, i] - v[1, b])
                    f2 += cbi * (sol[2, i] - v[2, b])
        im = 1.0 / mass[b]
        acc[0, b], acc[1, b], acc[2, b] = f0 * im, f1 * im, f2 * im


class ImplicitViscosity:
    """Backward-Euler viscosity of the liquid over a neighbour list (see the module)."""

    # per-particle arrays (sim/registry.py): one solve's, by solver index
    PARTICLE_ARRAYS = {k: (SOLVER, SCRATCH) for k in ("sol", "b", "diag", "inv_diag", "wall")}

    # relative residual |b - A v'| / |b| per component at which the iterations stop
    TOLERANCE = 1e-5
    MAX_ITERATIONS = 100

    def __init__(self, n):
        # three systems of one matrix (one per component), each measured against its b
        self.cg = CG(n, self.TOLERANCE, self.MAX_ITERATIONS, per_component=True)
        z = lambda: np.zeros((3, n))  # noqa: E731
        self.sol, self.b = z(), z()
        self.rows = n  # the CG runs over every row (zero off the unknowns), in order
        self.diag = np.zeros(n)
        self.inv_diag = np.zeros(n)
        self.wall = np.zeros(n)
        self.c = np.zeros(0)
        self.iterations = 0
        self.residual = 0.0
        self._args = None  # the operator's arguments during a solve

    def _apply(self, p, out):
        """out = A p (the CG operator)."""
        off, end, nbr, c, solve, diag, mass, dt = self._args
        apply(off, end, nbr, c, solve, diag, mass, dt, p, out)

    def solve(self, st, nl, walls, solve, h, v0, wall_friction, dt, react):
        """v of the unknowns <- backward-Euler viscosity over dt; ``react`` (3, N) <- the
        accelerations of the other particles (their share of the pair forces). Returns
        the iterations taken."""
        if self.c.shape[0] < nl.nbr.shape[0]:
            self.c = np.zeros(nl.nbr.shape[0])
        pair_weights(st.x, nl.off, nl.end, nl.nbr, nl.boff, nl.bend, nl.bnbr, walls.x, st.vol,
                     st.mu, solve, h, v0, wall_friction, self.c, self.diag, self.wall)
        c, x, b, cg = self.c, self.sol, self.b, self.cg
        rhs(nl.off, nl.end, nl.nbr, c, solve, st.mass, dt, st.v, b)
        start(solve, st.v, x)
        jacobi(solve, self.diag, st.mass, dt, self.inv_diag)
        self._args = (nl.off, nl.end, nl.nbr, c, solve, self.diag, st.mass, dt)
        self._apply(x, cg.q)
        np.subtract(b, cg.q, out=cg.r)
        it = cg.solve(self._apply, self.rows, self.inv_diag, b, x)
        self._args = None
        self.iterations = it
        self.residual = cg.residual
        reaction(st.x, nl.off, nl.end, nl.nbr, st.vol, st.mu, solve, h, st.mass, x, st.v, react)
        settle(nl.off, nl.end, nl.nbr, c, solve, self.wall, st.mass, dt, x, st.v)
        return it
