"""Elastic bodies: Solenthaler et al. 2007 §Elastic Bodies (the SPH version of Müller
et al. 2004 with a local reference shape), plasticity after O'Brien et al. 2002.

Every elastic particle i keeps bonds to its body neighbours j (elastic particles of the
same object within h when the bond was made) with the reference vector x_ij = r_i - r_j
taken then. Bonds live in a CSR table over the particles' output index (pid), built once
and changed only by fracture (phase change will add and remove them through the same
:func:`bond_table` / :func:`reference_geometry` pair). Contact between bodies, and with
fluid and walls, comes from the SPH pressure forces only: no bond is ever made by
contact, so touching bodies stay distinct.

Per elastic particle and step (``strain_stress`` then ``elastic_forces``):

    u_ji  = r_j - r_i + x_ij                       displacement difference
    J_i   = sum_j u_ji d_ij^T                      = (grad u_i)^T, d_ij = v_j K_i grad W(x_ij)
    F_i   = I + J_i                                deformation gradient
    eps_i = (F_i^T F_i - I) / 2                    Green-Saint-Venant strain
    sig_i = lam tr(eps_e) I + 2 G eps_e,           eps_e = eps_i - eps_plastic_i
    U_i   = v_i eps_e : sig_i / 2                  strain energy
    F_ji  = -dU_i/du_j = -v_i F_i sig_i d_ij       force on neighbour j, and -sum_j F_ji on i

The force is derived from U (docs/physics.md, elastic bodies): with the 1/2 in the strain the paper's printed
factor 2 (after Müller 2004, whose strain has no 1/2) would double the stiffness;
tests/test_elastic.py measures the absolute stiffness against E. Each particle gathers
its force from its own bonds, f_k = sum_j (v_k P_k d_kj - v_j P_j d_jk) with P = F sig,
which is exactly antisymmetric per bond pair: momentum is conserved to round-off and
nothing is scattered between threads.

Kernel: the paper's cosine kernel (kernels.elastic). Body volume: the paper's
v_i = m_i / sum_j m_j W(x_ij) overestimates the volume of surface particles (their
kernel sum misses the outside; an 8^3 block came out 10.7% too large in total), which
scales the strain energy and every force by the same error. We use the rest volume
v_i = m_i / rho0_i, which is exact for lattice-sampled bodies; with the gradient
correction the volumes' scale cancels in d_ij anyway.

Beyond the paper (a material switch, on by default): the plain SPH gradient is not
first-order consistent at surfaces and in sparse bond sets, so the measured stiffness
drifts from E there. ``K_i = -(sum_j v_j grad W(x_ij) x_ij^T)^-1`` (Bonet & Lok 1999)
restores sum_j d_ij x_ij^T = -I on the reference shape, so an affine deformation gives
its exact grad u at every particle. Because the reference shape only changes with the
bonds, K_i and every d_ij are computed once per bond change, not per step.
"""

import math

import numpy as np
from numba import njit, prange

from .bonds import Bonds, bond_table, components  # noqa: F401  (the bond table's home)
from ..kernels import elastic_dr


# ------------------------------------------------------------------ reference geometry

# the Bonet-Lok correction is used where the smallest eigenvalue of -M is at least this
# share of the largest (measured: 0.44 at the corners of lattice blocks two or more
# layers thick, 0 in a one-layer sheet)
CONDITION = 0.05
# ... and where it is at least this (a full neighbourhood has -M = I): a particle refrozen
# with a few bonds had 0.035 and |K| = 29, which blew the bond forces up (measured);
# every particle of a lattice block, corners included, has 0.206 or more
WEAKEST = 0.15

@njit(cache=True, parallel=True)
def _volumes(rows, offsets, active, rest_volume, vol):
    """Body volume of the particles ``rows``: the rest volume with a bond, else 0."""
    for a in prange(rows.shape[0]):
        i = rows[a]
        nb = 0
        for b in range(offsets[i], offsets[i + 1]):
            if active[b]:
                nb += 1
        vol[i] = rest_volume[i] if nb > 0 else 0.0


@njit(cache=True, parallel=True)
def _gradients(rows, offsets, nbr, x0, active, h, correct, vol, d, kmat):
    """Correction matrix K_i and bond gradients d_ij of the particles ``rows``."""
    for a in prange(rows.shape[0]):
        i = rows[a]
        # M = sum_j v_j grad W(x_ij) x_ij^T; K = -M^-1 (Bonet & Lok 1999), else I
        m = np.zeros((3, 3))
        for b in range(offsets[i], offsets[i + 1]):
            if active[b]:
                r = math.sqrt(x0[0, b] ** 2 + x0[1, b] ** 2 + x0[2, b] ** 2)
                g = vol[nbr[b]] * elastic_dr(r, h) / r
                for p in range(3):
                    for q in range(3):
                        m[p, q] += g * x0[p, b] * x0[q, b]
        k = np.eye(3)
        if correct[i]:
            # a flat or linear bond set (a refrozen film one or two particles thick) has
            # a singular or ill-conditioned M, whose inverse would multiply the forces
            # without bound: keep the plain gradient there
            ev = np.linalg.eigvalsh(-m)
            if ev[0] > CONDITION * ev[2] and ev[0] > WEAKEST:
                k = -np.linalg.inv(m)
        for p in range(3):
            for q in range(3):
                kmat[p, q, i] = k[p, q]
        for b in range(offsets[i], offsets[i + 1]):
            if active[b]:
                r = math.sqrt(x0[0, b] ** 2 + x0[1, b] ** 2 + x0[2, b] ** 2)
                g = vol[nbr[b]] * elastic_dr(r, h) / r
                for p in range(3):
                    d[p, b] = g * (k[p, 0] * x0[0, b] + k[p, 1] * x0[1, b] + k[p, 2] * x0[2, b])
            else:
                for p in range(3):
                    d[p, b] = 0.0


@njit(cache=True, parallel=True)
def _force_factors(rows, offsets, nbr, rev, vol, d, vd, vd_rev):
    for a in prange(rows.shape[0]):
        i = rows[a]
        for b in range(offsets[i], offsets[i + 1]):
            j, c = nbr[b], rev[b]
            for k in range(3):
                vd[k, b] = vol[i] * d[k, b]
                vd_rev[k, b] = vol[j] * d[k, c]


@njit(cache=True)
def _grow(rows, offsets, nbr, active, mark):
    """Mark the active bond partners of ``rows``; returns rows plus them (sorted)."""
    for a in range(rows.shape[0]):
        mark[rows[a]] = True
    for a in range(rows.shape[0]):
        i = rows[a]
        for b in range(offsets[i], offsets[i + 1]):
            if active[b]:
                mark[nbr[b]] = True
    out = np.flatnonzero(mark)
    mark[:] = False
    return out


def reference_geometry(bonds, rest_volume, h, correct, kmat=None, changed=None):
    """Body volumes and the bond gradients d_ij of the current bond table (in place).

    rest_volume : (N,) m^3 in pid order, m / rho0; correct : (N,) bool, Bonet-Lok
    correction per particle. Returns K (3, 3, N), the correction matrices (identity
    where off).

    ``changed`` (pids whose bonds were added or removed, with the partners of removed
    bonds) and the previous ``kmat`` recompute only what a bond edit can reach: volumes
    of ``changed``, gradients one bond further (they read the neighbours' volumes),
    force factors one more (they read the partner's gradient); the result is the same
    as a full recomputation, bit for bit (tests/test_phase.py), at the cost of a few
    hundred particles instead of all.
    """
    n = len(bonds.offsets) - 1
    rest_volume = np.ascontiguousarray(rest_volume, dtype=np.float64)
    correct = np.ascontiguousarray(correct, dtype=np.bool_)
    if changed is None or kmat is None:
        kmat = np.zeros((3, 3, n))
        ring1 = ring2 = ring3 = np.arange(n, dtype=np.int64)
    else:
        mark = np.zeros(n, dtype=np.bool_)
        ring1 = np.unique(np.asarray(changed, dtype=np.int64))
        ring2 = _grow(ring1, bonds.offsets, bonds.nbr, bonds.active, mark)
        ring3 = _grow(ring2, bonds.offsets, bonds.nbr, bonds.active, mark)
    _volumes(ring1, bonds.offsets, bonds.active, rest_volume, bonds.vol)
    _gradients(ring2, bonds.offsets, bonds.nbr, bonds.x0, bonds.active, float(h), correct,
               bonds.vol, bonds.d, kmat)
    _force_factors(ring3, bonds.offsets, bonds.nbr, bonds.rev, bonds.vol, bonds.d, bonds.vd,
                   bonds.vd_rev)
    return kmat


# ----------------------------------------------------------------------------- per step

@njit(cache=True, inline="always")
def grad_u_t(x, where, p, i, offsets, nbr, x0, d, active):
    """J_i = (grad u_i)^T = sum_j u_ji d_ij^T of particle pid p at solver index i, as nine
    scalars (row-major): a tuple, so that the hot loops allocate nothing."""
    j00 = j01 = j02 = j10 = j11 = j12 = j20 = j21 = j22 = 0.0
    xi0, xi1, xi2 = x[0, i], x[1, i], x[2, i]
    for b in range(offsets[p], offsets[p + 1]):
        if not active[b]:
            continue
        j = where[nbr[b]]
        u0 = x[0, j] - xi0 + x0[0, b]
        u1 = x[1, j] - xi1 + x0[1, b]
        u2 = x[2, j] - xi2 + x0[2, b]
        d0, d1, d2 = d[0, b], d[1, b], d[2, b]
        j00 += u0 * d0
        j01 += u0 * d1
        j02 += u0 * d2
        j10 += u1 * d0
        j11 += u1 * d1
        j12 += u1 * d2
        j20 += u2 * d0
        j21 += u2 * d1
        j22 += u2 * d2
    return j00, j01, j02, j10, j11, j12, j20, j21, j22


@njit(cache=True, parallel=True)
def displacement_gradients(x, where, elastic_pids, offsets, nbr, x0, d, active, out):
    """J = (grad u)^T of every elastic particle -> out (3, 3, N) by pid (for tests, output)."""
    for e in prange(elastic_pids.shape[0]):
        p = elastic_pids[e]
        jm = grad_u_t(x, where, p, where[p], offsets, nbr, x0, d, active)
        for r in range(3):
            for q in range(3):
                out[r, q, p] = jm[3 * r + q]


@njit(cache=True, inline="always")
def piola_row(out, p, f00, f01, f02, f10, f11, f12, f20, f21, f22, sxx, syy, szz, sxy, syz,
              szx):
    """out[p] = F sigma, row-major (F given by rows, sigma symmetric by its six values):
    the first Piola-Kirchhoff stress, or its increment F dsig (implicit_elastic.py)."""
    out[p, 0] = f00 * sxx + f01 * sxy + f02 * szx
    out[p, 1] = f00 * sxy + f01 * syy + f02 * syz
    out[p, 2] = f00 * szx + f01 * syz + f02 * szz
    out[p, 3] = f10 * sxx + f11 * sxy + f12 * szx
    out[p, 4] = f10 * sxy + f11 * syy + f12 * syz
    out[p, 5] = f10 * szx + f11 * syz + f12 * szz
    out[p, 6] = f20 * sxx + f21 * sxy + f22 * szx
    out[p, 7] = f20 * sxy + f21 * syy + f22 * syz
    out[p, 8] = f20 * szx + f21 * syz + f22 * szz


@njit(cache=True, parallel=True)
def strain_stress(x, where, elastic_pids, offsets, nbr, x0, d, active, lam, shear,
                  yield_strain, plastic_limit, creep, damping, dt, eps_p, eps_prev, piola,
                  strain_eq, energy, fit=None):
    """Strain, plastic flow, stress and P = F sig of every elastic particle.

    x : (3, N) positions in solver order; where : (N,) solver index of each pid.
    lam, shear, yield_strain, plastic_limit, creep : (N,) per pid (Pa, Pa, -, -, 1/s);
    yield_strain = inf disables plasticity.
    eps_p : (6, N) plastic strain (xx, yy, zz, xy, yz, zx), updated in place.
    damping : (N,) Pa s; adds 2 eta d(eps)/dt to the stress, the rate from ``eps_prev``
        (6, N), the total strain of the previous call (updated in place; no damping when
        dt = 0). The Green strain is objective, so a rigid rotation is not damped.
    piola : (N, 9) output P = F sig, row-major per particle (Pa). strain_eq : (N,) von Mises
    equivalent of the total strain (-). energy : (N,) strain energy density (J/m^3).
    fit : (N, 9) or None, output F = I + grad u row-major per particle (the Bonet-Lok fit the
    zero-energy term needs: implicit_elastic.ElasticEnergy), saving it a pass over the bonds.

    Written in scalars: small temporary arrays inside a prange loop are heap allocations
    (measured: 2.4x the cost of the whole loop on a 40k block).
    """
    for e in prange(elastic_pids.shape[0]):
        p = elastic_pids[e]
        f00, f01, f02, f10, f11, f12, f20, f21, f22 = grad_u_t(
            x, where, p, where[p], offsets, nbr, x0, d, active)
        f00 += 1.0
        f11 += 1.0
        f22 += 1.0
        if fit is not None:
            fit[p, 0], fit[p, 1], fit[p, 2] = f00, f01, f02
            fit[p, 3], fit[p, 4], fit[p, 5] = f10, f11, f12
            fit[p, 6], fit[p, 7], fit[p, 8] = f20, f21, f22
        # Green strain E = (F^T F - I) / 2
        exx = 0.5 * (f00 * f00 + f10 * f10 + f20 * f20 - 1.0)
        eyy = 0.5 * (f01 * f01 + f11 * f11 + f21 * f21 - 1.0)
        ezz = 0.5 * (f02 * f02 + f12 * f12 + f22 * f22 - 1.0)
        exy = 0.5 * (f00 * f01 + f10 * f11 + f20 * f21)
        eyz = 0.5 * (f01 * f02 + f11 * f12 + f21 * f22)
        ezx = 0.5 * (f02 * f00 + f12 * f10 + f22 * f20)
        tr = (exx + eyy + ezz) / 3.0
        strain_eq[p] = math.sqrt(2.0 / 3.0 * ((exx - tr) ** 2 + (eyy - tr) ** 2 + (ezz - tr) ** 2
                                             + 2.0 * (exy * exy + eyz * eyz + ezx * ezx)))
        # elastic strain and plastic flow (O'Brien 2002 / Müller 2004): von Mises on the
        # deviator of the elastic strain; a share creep*dt of the excess over the yield
        # strain flows into the plastic strain per step; |eps_p| is capped
        ex = exx - eps_p[0, p]
        ey = eyy - eps_p[1, p]
        ez = ezz - eps_p[2, p]
        gxy = exy - eps_p[3, p]
        gyz = eyz - eps_p[4, p]
        gzx = ezx - eps_p[5, p]
        if yield_strain[p] < np.inf:
            m = (ex + ey + ez) / 3.0
            dev = math.sqrt((ex - m) ** 2 + (ey - m) ** 2 + (ez - m) ** 2
                            + 2.0 * (gxy * gxy + gyz * gyz + gzx * gzx))
            if dev > yield_strain[p]:
                a = min(creep[p] * dt, 1.0) * (dev - yield_strain[p]) / dev
                eps_p[0, p] += a * (ex - m)
                eps_p[1, p] += a * (ey - m)
                eps_p[2, p] += a * (ez - m)
                eps_p[3, p] += a * gxy
                eps_p[4, p] += a * gyz
                eps_p[5, p] += a * gzx
                norm = math.sqrt(eps_p[0, p] ** 2 + eps_p[1, p] ** 2 + eps_p[2, p] ** 2
                                 + 2.0 * (eps_p[3, p] ** 2 + eps_p[4, p] ** 2
                                          + eps_p[5, p] ** 2))
                if norm > plastic_limit[p]:
                    for k in range(6):
                        eps_p[k, p] *= plastic_limit[p] / norm
                ex = exx - eps_p[0, p]
                ey = eyy - eps_p[1, p]
                ez = ezz - eps_p[2, p]
                gxy = exy - eps_p[3, p]
                gyz = eyz - eps_p[4, p]
                gzx = ezx - eps_p[5, p]
        # Saint-Venant-Kirchhoff (Hooke on the Green strain): sigma = lam tr(e) I + 2 G e
        lt = lam[p] * (ex + ey + ez)
        g2 = 2.0 * shear[p]
        sxx = lt + g2 * ex
        syy = lt + g2 * ey
        szz = lt + g2 * ez
        sxy = g2 * gxy
        syz = g2 * gyz
        szx = g2 * gzx
        energy[p] = 0.5 * (sxx * ex + syy * ey + szz * ez
                           + 2.0 * (sxy * gxy + syz * gyz + szx * gzx))
        if dt > 0.0 and damping[p] > 0.0:
            c2 = 2.0 * damping[p] / dt
            sxx += c2 * (exx - eps_prev[0, p])
            syy += c2 * (eyy - eps_prev[1, p])
            szz += c2 * (ezz - eps_prev[2, p])
            sxy += c2 * (exy - eps_prev[3, p])
            syz += c2 * (eyz - eps_prev[4, p])
            szx += c2 * (ezx - eps_prev[5, p])
        eps_prev[0, p] = exx
        eps_prev[1, p] = eyy
        eps_prev[2, p] = ezz
        eps_prev[3, p] = exy
        eps_prev[4, p] = eyz
        eps_prev[5, p] = ezx
        # first Piola-Kirchhoff P = F sigma, row-major
        piola_row(piola, p, f00, f01, f02, f10, f11, f12, f20, f21, f22,
                  sxx, syy, szz, sxy, syz, szx)


@njit(cache=True, parallel=True)
def elastic_forces(where, elastic_pids, offsets, nbr, vd, vd_rev, active, piola, mass, acc):
    """acc += f / m with f_k = sum_j (v_k P_k d_kj - v_j P_j d_jk) for elastic particles.

    vd, vd_rev : Bonds.vd, Bonds.vd_rev (3, B); piola : (N, 9) by pid; mass : (N,) by
    pid; acc : (3, N) by solver index (``where``). Gathered per particle (no atomics);
    each bond pair's two terms cancel in the sum over particles, so momentum is exact.
    """
    for e in prange(elastic_pids.shape[0]):
        k = elastic_pids[e]
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        for b in range(offsets[k], offsets[k + 1]):
            if not active[b]:
                continue
            j = nbr[b]
            s0 += vd[0, b]
            s1 += vd[1, b]
            s2 += vd[2, b]
            b0, b1, b2 = vd_rev[0, b], vd_rev[1, b], vd_rev[2, b]
            f0 += piola[j, 0] * b0 + piola[j, 1] * b1 + piola[j, 2] * b2
            f1 += piola[j, 3] * b0 + piola[j, 4] * b1 + piola[j, 5] * b2
            f2 += piola[j, 6] * b0 + piola[j, 7] * b1 + piola[j, 8] * b2
        i = where[k]
        acc[0, i] += (piola[k, 0] * s0 + piola[k, 1] * s1 + piola[k, 2] * s2 - f0) / mass[k]
        acc[1, i] += (piola[k, 3] * s0 + piola[k, 4] * s1 + piola[k, 5] * s2 - f1) / mass[k]
        acc[2, i] += (piola[k, 6] * s0 + piola[k, 7] * s1 + piola[k, 8] * s2 - f2) / mass[k]


@njit(cache=True, parallel=True)
def stretched_bonds(x, where, elastic_pids, offsets, nbr, x0, active, limit, broken):
    """Mark bonds whose length exceeds ``limit`` (per pid, a stretch ratio) times their
    reference length; returns how many. Both directions of a bond see the same length,
    so both are marked."""
    for e in prange(elastic_pids.shape[0]):
        p = elastic_pids[e]
        i = where[p]
        for b in range(offsets[p], offsets[p + 1]):
            if not active[b]:
                continue
            j = where[nbr[b]]
            r2 = (x[0, j] - x[0, i]) ** 2 + (x[1, j] - x[1, i]) ** 2 + (x[2, j] - x[2, i]) ** 2
            r02 = x0[0, b] ** 2 + x0[1, b] ** 2 + x0[2, b] ** 2
            lim = min(limit[p], limit[nbr[b]])
            broken[b] = r2 > lim * lim * r02
    return 0


def lame(young, poisson):
    """(lambda, G) in Pa from Young's modulus E (Pa) and Poisson's ratio nu."""
    lam = young * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson))
    g = young / (2.0 * (1.0 + poisson))
    return lam, g
