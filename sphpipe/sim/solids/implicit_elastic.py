"""Implicit elastic forces: one backward-Euler step of the bodies' strain energy, solved
matrix-free by conjugate gradients on the bond graph, with implicit zero-energy-mode
control. The elastic step then no longer bounds the time step (the P-wave speed drops
out of it), and bending is right at coarse resolution.

The energy is the project's own (sim/solids/elastic.py: Saint-Venant-Kirchhoff on the Green
strain of the SPH deformation gradient F_i, local reference shape per bond, plasticity
and fracture as there), plus a zero-energy-mode term. Backward Euler, linearised at the
start of the step (Baraff & Witkin 1998), for the velocities v' of the free elastic
particles:

    (M + dt D + dt^2 H) v' = M v + dt (f_other + f(x))

H the Gauss-Newton part of the energy's Hessian (the material stiffness, always positive
semi-definite: the geometric stiffness of the stress is left out, as in projected Newton
methods), D the Kelvin-Voigt damping on the Green strain rate (``damping``, here
implicit). Written as increments: with F_i's change dF_i = sum_j (w_j - w_i) d_ij^T
under a velocity field w, dE = sym(F^T dF), dsig = lam tr(dE) I + 2 G dE and dP = F dsig,
the product H w is minus the force sim/solids/elastic.py gives for P = dP. Particles that do not
move on their own (clamped, held, rigid ones bonded to an elastic body) are Dirichlet
rows with their own velocity.

Zero-energy modes (after Ganzenmueller 2015, Kugelstadt et al. 2021): with the Bonet-Lok
correction, F_i is the weighted least-squares fit of the bond vectors,
F_i = argmin_F sum_j w_ij |F x_ij - r_ij|^2 with w_ij = -v_j W'(|x_ij|) / |x_ij|, so the
fit's residuals e_ij = F_i x_ij - r_ij are the non-affine part of the deformation that
the strain does not see (the zero-energy modes, e.g. of bending a bar a few particles
thick). We add the energy

    U_z = sum_i (gamma E_i v_i / 2) sum_j w_ij |e_ij|^2.

Because F_i minimises the residual, dU_z/dF_i = 0 and the force is the residual's pair
force with F held fixed (envelope theorem): on i, +c_i w_ij e_ij, on j, -c_i w_ij e_ij.
It is exactly antisymmetric (momentum) and exerts no torque (the fit's normal equations,
sum_j w_ij e_ij x_ij^T = 0), is zero for every affine deformation (so it changes no
stretch or shear stiffness), and it is quadratic in the positions (e is linear in them),
so its Hessian is exact and constant. gamma is the material's ``zero_energy_control``;
particles whose correction is off (a film one or two particles thick, elastic.py) are
not fitted and take no such term.

Momentum: the forces given to the step are f(x) - (dt D + dt^2 H) v' / dt evaluated with
the solved v', a sum of antisymmetric pair terms whatever the CG residual, so the total
momentum changes by round-off only. Angular momentum is conserved by f(x) exactly and by
the linearised term to first order in dt (tests/test_implicit_elastic.py measures it).
"""

import numpy as np
from numba import njit, prange

from . import elastic
from ..linalg import CG
from .zero_energy import bond_weights, residual_flow
from ..registry import INDEX, PID, SCRATCH, STATE, TABLE


# ------------------------------------------------------------------------- kernels

@njit(cache=True, parallel=True)
def deformation(y, where, pids, offsets, nbr, x0, d, active, identity, out):
    """out (N, 9) row-major by pid: sum_j u_ji d_ij^T with u_ji = y_j - y_i + x0_ij (pass
    a zero x0 for a velocity field), plus I when ``identity`` (F from positions)."""
    for e in prange(pids.shape[0]):
        p = pids[e]
        jm = elastic.grad_u_t(y, where, p, where[p], offsets, nbr, x0, d, active)
        for k in range(9):
            out[p, k] = jm[k]
        if identity:
            out[p, 0] += 1.0
            out[p, 4] += 1.0
            out[p, 8] += 1.0


@njit(cache=True, parallel=True)
def stress_increment(pids, F, dF, lam, shear, damping, a, b, dP):
    """dP = F dsig of dF (N, 9 by pid) with dsig = lam' tr(dE) I + 2 G' dE, dE = sym(F^T dF),
    lam' = a lam, G' = a G + b damping (a = dt^2, b = dt: the system's stiffness and
    damping parts)."""
    for e in prange(pids.shape[0]):
        p = pids[e]
        f00, f01, f02 = F[p, 0], F[p, 1], F[p, 2]
        f10, f11, f12 = F[p, 3], F[p, 4], F[p, 5]
        f20, f21, f22 = F[p, 6], F[p, 7], F[p, 8]
        g00, g01, g02 = dF[p, 0], dF[p, 1], dF[p, 2]
        g10, g11, g12 = dF[p, 3], dF[p, 4], dF[p, 5]
        g20, g21, g22 = dF[p, 6], dF[p, 7], dF[p, 8]
        # dE = (F^T dF + dF^T F) / 2
        exx = f00 * g00 + f10 * g10 + f20 * g20
        eyy = f01 * g01 + f11 * g11 + f21 * g21
        ezz = f02 * g02 + f12 * g12 + f22 * g22
        exy = 0.5 * (f00 * g01 + f10 * g11 + f20 * g21 + g00 * f01 + g10 * f11 + g20 * f21)
        eyz = 0.5 * (f01 * g02 + f11 * g12 + f21 * g22 + g01 * f02 + g11 * f12 + g21 * f22)
        ezx = 0.5 * (f02 * g00 + f12 * g10 + f22 * g20 + g02 * f00 + g12 * f10 + g22 * f20)
        lt = a * lam[p] * (exx + eyy + ezz)
        g2 = 2.0 * (a * shear[p] + b * damping[p])
        sxx = lt + g2 * exx
        syy = lt + g2 * eyy
        szz = lt + g2 * ezz
        sxy = g2 * exy
        syz = g2 * eyz
        szx = g2 * ezx
        elastic.piola_row(dP, p, f00, f01, f02, f10, f11, f12, f20, f21, f22,
                          sxx, syy, szz, sxy, syz, szx)


@njit(cache=True, parallel=True)
def fit_sums(offsets, nbr, x0, active, vol, wgt, out):
    """out (3, N by pid) = sum_j v_j w_kj x0_kj: what k's own zero-energy term needs of
    the bond geometry (:func:`pair_forces`), 0 for a full symmetric neighbourhood."""
    n = offsets.shape[0] - 1
    for k in prange(n):
        a0 = a1 = a2 = 0.0
        for b in range(offsets[k], offsets[k + 1]):
            if active[b]:
                s = vol[nbr[b]] * wgt[b]
                a0 += s * x0[0, b]
                a1 += s * x0[1, b]
                a2 += s * x0[2, b]
        out[0, k], out[1, k], out[2, k] = a0, a1, a2


@njit(cache=True, parallel=True)
def pair_forces(y, where, recv, offsets, nbr, rev, x0, active, vd, vd_rev, P, F, vol, wgt,
                ak, coef, scale, plastic, rot, ep, out):
    """out (3, N by pid) = the stress forces of P (sim/elastic.elastic_forces: sum_j
    v_k P_k d_kj - v_j P_j d_jk) plus ``scale`` times the zero-energy-mode forces of the
    field y (positions by solver index through ``where``, or a velocity field) with the
    fits F: +c_k w_kj e_kj from k's own term, -c_j w_jk e_jk from each partner's, where
    e_kj = F_k x0_kj - (y_k - y_j) and c = ``coef`` (0 where not fitted). With
    ``plastic``, the residuals are taken less their plastic part R ep (``rot`` (N, 9) the
    rotations of the fits, ``ep`` (3, B) per bond slot in the rest frame: residual_flow).
    k's own term is summed as c_k (F_k a_k - sum_j v_j w_kj (y_k - y_j + R_k ep_kj)) with
    ``ak`` = :func:`fit_sums` (w_kj = v_j wgt: F_k leaves the bond loop). Gathered per
    receiver, no atomics."""
    for e in prange(recv.shape[0]):
        k = recv[e]
        i = where[k]
        yk0, yk1, yk2 = y[0, i], y[1, i], y[2, i]
        s0 = s1 = s2 = 0.0
        f0 = f1 = f2 = 0.0
        z0 = z1 = z2 = 0.0   # the partners' terms
        q0 = q1 = q2 = 0.0   # sum_j v_j w_kj (y_k - y_j), for k's own term
        p0 = p1 = p2 = 0.0   # sum_j v_j w_kj ep_kj (plastic), for k's own term
        ck = coef[k]
        for b in range(offsets[k], offsets[k + 1]):
            if not active[b]:
                continue
            j = nbr[b]
            s0 += vd[0, b]
            s1 += vd[1, b]
            s2 += vd[2, b]
            b0, b1, b2 = vd_rev[0, b], vd_rev[1, b], vd_rev[2, b]
            f0 += P[j, 0] * b0 + P[j, 1] * b1 + P[j, 2] * b2
            f1 += P[j, 3] * b0 + P[j, 4] * b1 + P[j, 5] * b2
            f2 += P[j, 6] * b0 + P[j, 7] * b1 + P[j, 8] * b2
            cj = coef[j]
            if ck == 0.0 and cj == 0.0:
                continue
            jj = where[j]
            r0 = yk0 - y[0, jj]
            r1 = yk1 - y[1, jj]
            r2 = yk2 - y[2, jj]
            wb = wgt[b]
            if ck != 0.0:
                sk = vol[j] * wb
                q0 += sk * r0
                q1 += sk * r1
                q2 += sk * r2
                if plastic:
                    p0 += sk * ep[0, b]
                    p1 += sk * ep[1, b]
                    p2 += sk * ep[2, b]
            if cj != 0.0:  # j's fit: e_jk = F_j x0_jk - r_jk = -(F_j x0_kj - r_kj), -c_j w_jk e_jk
                x00, x01, x02 = x0[0, b], x0[1, b], x0[2, b]
                wj = cj * vol[k] * wb
                e0 = F[j, 0] * x00 + F[j, 1] * x01 + F[j, 2] * x02 - r0
                e1 = F[j, 3] * x00 + F[j, 4] * x01 + F[j, 5] * x02 - r1
                e2 = F[j, 6] * x00 + F[j, 7] * x01 + F[j, 8] * x02 - r2
                if plastic:
                    c = rev[b]
                    g0, g1, g2 = ep[0, c], ep[1, c], ep[2, c]
                    e0 += rot[j, 0] * g0 + rot[j, 1] * g1 + rot[j, 2] * g2
                    e1 += rot[j, 3] * g0 + rot[j, 4] * g1 + rot[j, 5] * g2
                    e2 += rot[j, 6] * g0 + rot[j, 7] * g1 + rot[j, 8] * g2
                z0 += wj * e0
                z1 += wj * e1
                z2 += wj * e2
        if ck != 0.0:  # k's own fit: sum_j c_k w_kj e_kj, e_kj = F_k x0_kj - r_kj (- R_k ep_kj)
            a0, a1, a2 = ak[0, k], ak[1, k], ak[2, k]
            if plastic:
                q0 += rot[k, 0] * p0 + rot[k, 1] * p1 + rot[k, 2] * p2
                q1 += rot[k, 3] * p0 + rot[k, 4] * p1 + rot[k, 5] * p2
                q2 += rot[k, 6] * p0 + rot[k, 7] * p1 + rot[k, 8] * p2
            z0 += ck * (F[k, 0] * a0 + F[k, 1] * a1 + F[k, 2] * a2 - q0)
            z1 += ck * (F[k, 3] * a0 + F[k, 4] * a1 + F[k, 5] * a2 - q1)
            z2 += ck * (F[k, 6] * a0 + F[k, 7] * a1 + F[k, 8] * a2 - q2)
        out[0, k] = (P[k, 0] * s0 + P[k, 1] * s1 + P[k, 2] * s2 - f0) + scale * z0
        out[1, k] = (P[k, 3] * s0 + P[k, 4] * s1 + P[k, 5] * s2 - f1) + scale * z1
        out[2, k] = (P[k, 6] * s0 + P[k, 7] * s1 + P[k, 8] * s2 - f2) + scale * z2


@njit(cache=True, parallel=True)
def system_apply(recv, free, mass, w, kw, out):
    """out = M w + kw on the free rows, 0 on the others (Dirichlet); kw = -(dt D + dt^2 H) w
    comes in as the force increment, so out = M w - kw."""
    for e in prange(recv.shape[0]):
        k = recv[e]
        if free[k]:
            for c in range(3):
                out[c, k] = mass[k] * w[c, k] - kw[c, k]
        else:
            for c in range(3):
                out[c, k] = 0.0


@njit(cache=True, parallel=True)
def geometry_sums(offsets, nbr, rev, active, d, vol, wgt, gd, gw):
    """Per particle k, what its Jacobi diagonal needs of the bond geometry: gd = sum_j
    v_j |d_jk|^2 (w_k enters F_j through d_jk; 1/m) and gw = sum_j w_kj, the
    least-squares weights (1/m^2)."""
    n = offsets.shape[0] - 1
    for k in prange(n):
        a = 0.0
        c = 0.0
        for q in range(offsets[k], offsets[k + 1]):
            if active[q]:
                j = nbr[q]
                r = rev[q]
                a += vol[j] * (d[0, r] ** 2 + d[1, r] ** 2 + d[2, r] ** 2)
                c += vol[j] * wgt[q]
        gd[k] = a
        gw[k] = c


@njit(cache=True, parallel=True)
def jacobi_diagonal(recv, free, gd, gw, lam, shear, damping, coef, mass, a, b, out):
    """1 / diag(M + dt D + dt^2 H) per free row, estimated from the particle's own moduli
    and its bond sums (geometry_sums): m + (dt^2 (lam + 2G) + 2 dt eta) gd + 2 dt^2 c gw;
    0 on Dirichlet rows."""
    for e in prange(recv.shape[0]):
        k = recv[e]
        if free[k]:
            s = (a * (lam[k] + 2.0 * shear[k]) + 2.0 * b * damping[k]) * gd[k]
            out[k] = 1.0 / (mass[k] + s + 2.0 * a * coef[k] * gw[k])
        else:
            out[k] = 0.0


@njit(cache=True, parallel=True)
def start_velocity(recv, where, v, dv, out):
    """out = v + dv on the receivers (v by solver index, dv and out by pid)."""
    for e in prange(recv.shape[0]):
        k = recv[e]
        i = where[k]
        for c in range(3):
            out[c, k] = v[c, i] + dv[c, k]


@njit(cache=True, parallel=True)
def first_residual(recv, free, where, mass, acc, f, kf, dv, dt, r, load):
    """r = dt (m a_other + f(x)) + Kf(v + dv) - M dv (the residual of the guess dv) and
    load = dt (m a_other + f(x)) on the free rows, 0 on the others."""
    for e in prange(recv.shape[0]):
        k = recv[e]
        i = where[k]
        for c in range(3):
            if free[k]:
                load[c, k] = dt * (mass[k] * acc[c, i] + f[c, k])
                r[c, k] = load[c, k] + kf[c, k] - mass[k] * dv[c, k]
            else:
                load[c, k] = 0.0
                r[c, k] = 0.0


@njit(cache=True, parallel=True)
def effective_forces(recv, where, mass, f, kf, dt, acc):
    """acc += (f(x) + Kf(v') / dt) / m: the step's elastic force at the solved velocities
    v', on every receiver (free and Dirichlet rows alike)."""
    for e in prange(recv.shape[0]):
        k = recv[e]
        i = where[k]
        for c in range(3):
            acc[c, i] += (f[c, k] + kf[c, k] / dt) / mass[k]


@njit(cache=True, parallel=True)
def clear_dirichlet(recv, free, a):
    for e in prange(recv.shape[0]):
        k = recv[e]
        if not free[k]:
            for c in range(3):
                a[c, k] = 0.0


@njit(cache=True, parallel=True)
def free_rows(recv, where, is_elastic, movable, waiting, free):
    """free[pid]: an elastic particle that moves on its own (not held, not waiting)."""
    for e in prange(recv.shape[0]):
        k = recv[e]
        i = where[k]
        free[k] = is_elastic[k] and movable[i] and not waiting[i]


@njit(cache=True, parallel=True)
def zero_energy_coefficients(gamma, lam, shear, vol, fitted, is_elastic, coef):
    """c = gamma E v per pid, E = G (3 lam + 2 G) / (lam + G) from the (temperature-
    scaled) Lame parameters; 0 where the particle is not elastic or its F is no fit."""
    for p in prange(coef.shape[0]):
        c = 0.0
        if fitted[p] and is_elastic[p] and lam[p] + shear[p] > 0.0:
            young = shear[p] * (3.0 * lam[p] + 2.0 * shear[p]) / (lam[p] + shear[p])
            c = gamma[p] * young * vol[p]
        coef[p] = c


class ElasticEnergy:
    """The elastic force at the current positions, by pid (``f``): the stress of the
    bodies' strain energy (sim/solids/elastic.py) plus the zero-energy-mode term, over an
    :class:`ElasticForces` (moduli, plastic strain, bond table and its gradients).

    The start of :class:`ImplicitElasticity`'s step, and on the explicit path the force
    itself (ElasticForces with a material's ``zero_energy_control``): there the
    Kelvin-Voigt damping is explicit too (``damped``), here it is in the implicit system.
    """

    # per-particle arrays (sim/registry.py), by pid
    PARTICLE_ARRAYS = {
        **{k: (PID, TABLE) for k in ("gamma", "fitted", "ak", "no_damping", "stress_damping")},
        **{k: (PID, SCRATCH) for k in ("f", "F", "coef", "rot")},
    }

    def __init__(self, forces, zero_energy, damped=False):
        self.el = forces
        n = len(forces.mass)
        nb = len(forces.bonds.nbr)
        self.gamma = np.ascontiguousarray(zero_energy, dtype=np.float64)
        self.f = np.zeros((3, n))
        self.F = np.zeros((n, 9))
        self.coef = np.zeros(n)
        self.fitted = np.zeros(n, dtype=np.bool_)
        self.wgt = np.zeros(nb)
        self.ak = np.zeros((3, n))   # fit_sums of the bond table
        self.rot = np.zeros((n, 9))
        self.ep = np.zeros((3, nb))  # plastic residual per bond slot, rest frame
        self.no_damping = np.zeros(n)
        # the strain rate's damping in the stress: explicit only
        self.stress_damping = forces.damping if damped else self.no_damping
        self.plastic = False  # any elastic particle can yield (set with the geometry)
        self.version = -1

    def _geometry(self):
        """What follows the bond table (after a refresh): the least-squares weights, which
        particles' F is the Bonet-Lok fit."""
        el, b = self.el, self.el.bonds
        self.version = el.version
        bond_weights(b.offsets, b.nbr, b.x0, b.active, float(el.h), self.wgt)
        fit_sums(b.offsets, b.nbr, b.x0, b.active, b.vol, self.wgt, self.ak)
        eye = np.eye(3)[:, :, None]
        self.fitted = el.correct & ~np.all(el.kmat == eye, axis=(0, 1))
        self.F[:] = 0.0
        self.ep[:, ~b.active] = 0.0  # a slot freed (and maybe taken again) starts unstrained
        self.plastic = bool(np.isfinite(el.yield_strain[el.pids]).any())

    def prepare(self, state, dt):
        """Strain, plastic flow and stress at the current positions, the fits F, the
        zero-energy coefficients, and the elastic force there -> ``self.f`` (by pid)."""
        el = self.el
        if self.version != el.version:
            self._geometry()
        b, where, recv = el.bonds, el.solids.where, el.force_pids
        # strain, plastic flow, stress at x (damping: see the class), and the fits F there
        elastic.strain_stress(state.x, where, el.pids, b.offsets, b.nbr, b.x0, b.d,
                              b.active, el.lam, el.shear, el.yield_strain, el.plastic_limit,
                              el.creep, self.stress_damping, dt, el.eps_p, el.eps_prev,
                              el.piola, el.strain, el.energy, self.F)
        # the zero-energy coefficients c = gamma E v
        zero_energy_coefficients(self.gamma, el.lam, el.shear, b.vol, self.fitted,
                                 el.solids.is_elastic, self.coef)
        # plastic flow of the zero-energy residuals (as the strain's, above)
        plastic = self.plastic
        if plastic:
            residual_flow(state.x, where, el.pids, b.offsets, b.nbr, b.x0, b.active, b.vol,
                          self.wgt, self.F, self.coef, el.yield_strain, el.plastic_limit,
                          el.creep, dt, self.rot, self.ep)
        # f(x): stress and zero-energy forces at the start of the step
        pair_forces(state.x, where, recv, b.offsets, b.nbr, b.rev, b.x0, b.active, b.vd,
                    b.vd_rev, el.piola, self.F, b.vol, self.wgt, self.ak, self.coef, 1.0,
                    plastic, self.rot, self.ep, self.f)


class ImplicitElasticity(ElasticEnergy):
    """The backward-Euler elastic step of one run over its :class:`ElasticForces`
    (moduli, plastic strain, bond table and its gradients), in pid order.

    ``step(state, dt)`` adds the step's elastic accelerations to ``state.a`` (after the
    other non-pressure forces, which enter the solve as a known load). ``iterations`` and
    ``residual`` (relative) describe the last solve.
    """

    # per-particle arrays (sim/registry.py), by pid: dv is the next solve's first guess
    PARTICLE_ARRAYS = {
        "dv": (PID, STATE), "gd": (PID, TABLE), "gw": (PID, TABLE), "ident": (PID, INDEX),
        **{k: (PID, SCRATCH) for k in ("vel", "rhs", "kv", "kw", "dF", "dP", "inv_diag",
                                       "free")},
    }

    def __init__(self, forces, zero_energy, tolerance=1e-3, max_iterations=200):
        super().__init__(forces, zero_energy)
        n = len(forces.mass)
        nb = len(forces.bonds.nbr)
        # one system in 3N unknowns, measured against the step's load or the first
        # residual, the larger (see _solve)
        self.cg = CG(n, tolerance, max_iterations, per_component=False, against_first=True)
        z3 = lambda: np.zeros((3, n))  # noqa: E731
        self.vel, self.dv, self.rhs = z3(), z3(), z3()
        self.kv, self.kw = z3(), z3()
        self.dF = np.zeros((n, 9))
        self.dP = np.zeros((n, 9))
        self.inv_diag = np.zeros(n)
        self.gd = np.zeros(n)
        self.gw = np.zeros(n)
        self.free = np.zeros(n, dtype=np.bool_)
        self.zero_x0 = np.zeros((3, nb))
        self.ident = np.arange(n, dtype=np.int64)
        self.contact = None  # this step's ImplicitContact (set by step)
        self.dt = 0.0  # the step's, for the CG operator (_apply)
        self.iterations = 0
        self.residual = 0.0

    def _geometry(self):
        """ElasticEnergy's, the Jacobi diagonal's bond sums, no stale stress increments."""
        super()._geometry()
        b = self.el.bonds
        geometry_sums(b.offsets, b.nbr, b.rev, b.active, b.d, b.vol, self.wgt, self.gd,
                      self.gw)
        self.dP[:] = 0.0
        self.dF[:] = 0.0

    def force_increment(self, w, dt, out):
        """out = Kf(w) = -(dt D + dt^2 H) w: the change of the elastic forces (by pid) under
        the velocity field w over dt (stress part linearised, zero-energy part exact)."""
        el, b = self.el, self.el.bonds
        deformation(w, self.ident, el.pids, b.offsets, b.nbr, self.zero_x0, b.d, b.active,
                    False, self.dF)
        stress_increment(el.pids, self.F, self.dF, el.lam, el.shear, el.damping, dt * dt, dt,
                         self.dP)
        pair_forces(w, self.ident, el.force_pids, b.offsets, b.nbr, b.rev, b.x0, b.active,
                    b.vd, b.vd_rev, self.dP, self.dF, b.vol, self.wgt, self.ak, self.coef,
                    dt * dt, False, self.rot, self.ep, out)
        if self.contact is not None:
            self.contact.increment(w, dt * dt, out)

    def _apply(self, w, out):
        """out = (M + dt D + dt^2 H) w on the free rows (the CG operator); self.kw = Kf(w)."""
        self.force_increment(w, self.dt, self.kw)
        system_apply(self.el.force_pids, self.free, self.el.mass, w, self.kw, out)

    def step(self, state, dt, contact=None, rigid_bodies=None):
        """acc += the step's elastic force / m, backward Euler over dt (state.a holds the
        other non-pressure forces, the solve's known load). ``contact``: an
        implicit_contact.ImplicitContact of this step, or None: the stiffness of the
        contact forces in state.a, taken implicitly too (their change over the step
        joins the elastic forces'). ``rigid_bodies`` is the corotated path's (here rigid
        particles are Dirichlet rows that take the reaction)."""
        self.contact = contact
        if not self.el.n:
            return
        self.prepare(state, dt)
        el = self.el
        where, recv = el.solids.where, el.force_pids
        # the system: free rows, Jacobi preconditioner
        free_rows(recv, where, el.solids.is_elastic, state.movable, state.waiting, self.free)
        jacobi_diagonal(recv, self.free, self.gd, self.gw, el.lam, el.shear, el.damping,
                        self.coef, el.mass, dt * dt, dt, self.inv_diag)
        if self.contact is not None:
            self.contact.diagonal(dt * dt, self.inv_diag)
        # the first guess dv (last step's) and its residual; kv = Kf(v + dv), which the
        # iterations keep up to date with dv
        clear_dirichlet(recv, self.free, self.dv)
        start_velocity(recv, where, state.v, self.dv, self.vel)
        self.force_increment(self.vel, dt, self.kv)
        first_residual(recv, self.free, where, el.mass, state.a, self.f, self.kv, self.dv, dt,
                       self.cg.r, self.rhs)
        # the velocity change dv: preconditioned conjugate gradients
        self._solve(dt)
        # the step's elastic forces at v + dv (antisymmetric pair terms: momentum exact)
        effective_forces(recv, where, el.mass, self.f, self.kv, dt, state.a)

    def _solve(self, dt):
        """CG (sim/linalg.py) on (M + dt D + dt^2 H) dv = r from self.cg.r (the guess's
        residual); kv follows dv. The residual is measured against the step's load (dt
        (m a_other + f(x)), which balances in a body at rest) or the first residual, the
        larger."""
        self.dt = dt
        cg = self.cg
        cg.solve(self._apply, self.el.force_pids, self.inv_diag, self.rhs, self.dv,
                 ((self.kw, self.kv),))
        self.iterations = cg.iterations
        self.residual = cg.residual
