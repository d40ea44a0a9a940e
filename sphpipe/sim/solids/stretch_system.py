"""The stretch system of corotated elasticity (Kugelstadt et al. 2021, "Fast Corotated
Elastic SPH Solids with Implicit Zero-Energy Mode Control", §4): with the rotations R_i
held for the step, the stretch energy E_mu = sum_i v_i G_i |F_i - R_i|^2 and the
zero-energy-mode energy U_z (sim/solids/implicit_elastic.py) are quadratic in the
positions, and their Hessian is one N x N matrix K, the same for x, y and z. The backward
Euler step of a body's free particles solves

    A dv = dt f(x~),      A = M + dt^2 K,

which this module assembles per elastic body (a connected component of its elastic
particles over their bonds), factorises once (sparse Cholesky, CHOLMOD through cholespy:
chosen by measurement, docs/physics.md) and reuses: exactly while the step, the moduli and
the bonds are those of the factor, as the preconditioner of conjugate gradients on the
current A once they have moved on (a melt in progress, another step), until
:class:`StretchFactors` is told to refactor the bodies that changed.

Entries (F_i = I + sum_j (y_j - y_i + x0_ij) d_ij^T per coordinate y of the positions):
with g_ij = d_ij for a bond and g_ii = -sum_j d_ij, the stretch part is
K_pq += 2 G_i v_i g_ip . g_iq over the particles i whose F sees both p and q; the
zero-energy part, with e_ij = F_i x0_ij - (y_i - y_j) and its coefficients h_ij (e is
linear in y: h_ij,m = d_im . x0_ij (+1 for m = j), h_ij,i = -sum_m d_im . x0_ij - 1), is
K_pq += c_i v_j w_ij h_ij,p h_ij,q (c = gamma E v, w the least-squares weights:
zero_energy.py). Rows and columns are the free particles; a Dirichlet particle (held,
rigid, waiting) enters the right-hand side only.
"""

import time

import numpy as np
import scipy.sparse as sp
from numba import njit, prange


@njit(cache=True)
def _block_sizes(ks, offsets, nbr, active, loc, out):
    """out[e] = (number of free particles in S_k)^2 for k = ks[e]."""
    for e in range(ks.shape[0]):
        k = ks[e]
        m = 1 if loc[k] >= 0 else 0
        for b in range(offsets[k], offsets[k + 1]):
            if active[b] and loc[nbr[b]] >= 0:
                m += 1
        out[e] = m * m


@njit(cache=True, parallel=True)
def _blocks(ks, start, offsets, nbr, x0, active, d, vol, shear, coef, wgt, a, loc,
            rows, cols, vals):
    """The triplets of a dt^2 K per particle k = ks[e] from start[e] on (see the module)."""
    for e in prange(ks.shape[0]):
        k = ks[e]
        lo, hi = offsets[k], offsets[k + 1]
        m = 1
        for b in range(lo, hi):
            if active[b]:
                m += 1
        idx = np.empty(m, dtype=np.int64)  # S_k: k, then its bond partners
        slot = np.empty(m, dtype=np.int64)
        g = np.zeros((m, 3))
        idx[0] = k
        slot[0] = -1
        q = 1
        for b in range(lo, hi):
            if active[b]:
                idx[q] = nbr[b]
                slot[q] = b
                for c in range(3):
                    g[q, c] = d[c, b]
                    g[0, c] -= d[c, b]
                q += 1
        blk = np.zeros((m, m))
        s = 2.0 * a * shear[k] * vol[k]
        if s != 0.0:
            for p in range(m):
                for r in range(m):
                    blk[p, r] = s * (g[p, 0] * g[r, 0] + g[p, 1] * g[r, 1] + g[p, 2] * g[r, 2])
        ck = coef[k]
        if ck != 0.0:
            h = np.empty(m)
            for t in range(1, m):
                b = slot[t]
                w = a * ck * vol[idx[t]] * wgt[b]
                tot = 0.0
                for p in range(1, m):
                    c = slot[p]
                    hp = d[0, c] * x0[0, b] + d[1, c] * x0[1, b] + d[2, c] * x0[2, b]
                    h[p] = hp
                    tot += hp
                h[t] += 1.0
                h[0] = -tot - 1.0
                for p in range(m):
                    for r in range(m):
                        blk[p, r] += w * h[p] * h[r]
        o = start[e]
        for p in range(m):
            lp = loc[idx[p]]
            if lp < 0:
                continue
            for r in range(m):
                lr = loc[idx[r]]
                if lr < 0:
                    continue
                rows[o] = lp
                cols[o] = lr
                vals[o] = blk[p, r]
                o += 1


def assemble(ks, rows_pid, bonds, shear, coef, wgt, mass, dt, chunk=4000):
    """A = M + dt^2 K (scipy CSR) over the free particles ``rows_pid`` (pid order), from
    the blocks of the elastic particles ``ks`` whose F sees them."""
    b = bonds
    n = len(rows_pid)
    loc = np.full(len(b.offsets) - 1, -1, dtype=np.int64)
    loc[rows_pid] = np.arange(n)
    a = dt * dt
    total = sp.diags(mass[rows_pid].astype(np.float64), format="csr")
    for s in range(0, len(ks), chunk):
        part = np.ascontiguousarray(ks[s:s + chunk])
        sizes = np.zeros(len(part), dtype=np.int64)
        _block_sizes(part, b.offsets, b.nbr, b.active, loc, sizes)
        start = np.zeros(len(part), dtype=np.int64)
        np.cumsum(sizes[:-1], out=start[1:])
        m = int(sizes.sum())
        r = np.empty(m, dtype=np.int64)
        c = np.empty(m, dtype=np.int64)
        v = np.empty(m)
        _blocks(part, start, b.offsets, b.nbr, b.x0, b.active, b.d, b.vol, shear, coef, wgt,
                a, loc, r, c, v)
        total = total + sp.csr_matrix((v, (r, c)), shape=(n, n))
    total.sum_duplicates()
    return total


class Factor:
    """One body's factorised A: its free pids, the matrix (CSR arrays), the step and the
    stamp of what it was made from (corotated.py), and the time the factorisation took.
    The factor itself is the library's object (``TRANSIENT``: a checkpoint keeps the
    matrix, and a resumed run factorises it again, to the same bits)."""

    TRANSIENT = ("solver",)

    def __init__(self, pids, matrix, dt, stamp):
        self.pids = pids
        self.dt = dt
        self.stamp = stamp
        csr = matrix.tocsr()
        self.indptr = csr.indptr.astype(np.int32)
        self.indices = csr.indices.astype(np.int32)
        self.data = np.ascontiguousarray(csr.data, dtype=np.float64)
        self.nnz = int(csr.nnz)
        self.rhs = np.zeros((len(pids), 3))
        self.out = np.zeros((len(pids), 3))
        self.solver = None
        t0 = time.perf_counter()
        self._factorise()
        self.seconds = time.perf_counter() - t0

    def _factorise(self):
        from cholespy import CholeskySolverD, MatrixType  # the factorisation library

        self.solver = CholeskySolverD(len(self.pids), self.indptr, self.indices, self.data,
                                      MatrixType.CSR)

    def solve(self, r, z):
        """z[:, pids] = A^-1 r[:, pids] (fields (3, N) by pid)."""
        if getattr(self, "solver", None) is None:
            self._factorise()
        np.copyto(self.rhs, r[:, self.pids].T)
        self.solver.solve(self.rhs, self.out)
        z[:, self.pids] = self.out.T
