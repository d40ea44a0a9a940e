"""Zero-energy-mode control of implicit elasticity (sim/solids/implicit_elastic.py; after
Ganzenmueller 2015 and Kugelstadt et al. 2021): the least-squares weights of the
Bonet-Lok fit F_i, whose residuals e_ij = F_i x_ij - r_ij are the non-affine part of the
bonds' deformation that the SPH strain does not see, and the plastic flow of those
residuals by the strain's own law (elastic.py), so that the term, which would otherwise
never yield, does not hold a plastic body to its rest shape. The residual energy and its
forces are in implicit_elastic.pair_forces.
"""

import math

import numpy as np
from numba import njit, prange

from ..kernels import elastic_dr


@njit(cache=True, parallel=True)
def bond_weights(offsets, nbr, x0, active, h, out):
    """w_ij / v_j = -W'(|x_ij|) / |x_ij| per bond slot (1/m^5), the least-squares weights
    of the Bonet-Lok fit without the partner's volume."""
    n = offsets.shape[0] - 1
    for i in prange(n):
        for b in range(offsets[i], offsets[i + 1]):
            if active[b]:
                r = math.sqrt(x0[0, b] ** 2 + x0[1, b] ** 2 + x0[2, b] ** 2)
                out[b] = -elastic_dr(r, h) / r
            else:
                out[b] = 0.0


@njit(cache=True, inline="always")
def _polar_rotation(a00, a01, a02, a10, a11, a12, a20, a21, a22):
    """R of the polar decomposition F = R U (Higham's iteration X <- (X + X^-T) / 2,
    quadratic from the first steps for the strains of a body), as nine scalars."""
    for _ in range(12):
        c00 = a11 * a22 - a12 * a21
        c01 = a12 * a20 - a10 * a22
        c02 = a10 * a21 - a11 * a20
        c10 = a02 * a21 - a01 * a22
        c11 = a00 * a22 - a02 * a20
        c12 = a01 * a20 - a00 * a21
        c20 = a01 * a12 - a02 * a11
        c21 = a02 * a10 - a00 * a12
        c22 = a00 * a11 - a01 * a10
        det = a00 * c00 + a01 * c01 + a02 * c02
        if det == 0.0:
            break
        g = 0.5 / det  # X^-T = cofactor matrix / det
        a00, a01, a02 = 0.5 * a00 + g * c00, 0.5 * a01 + g * c01, 0.5 * a02 + g * c02
        a10, a11, a12 = 0.5 * a10 + g * c10, 0.5 * a11 + g * c11, 0.5 * a12 + g * c12
        a20, a21, a22 = 0.5 * a20 + g * c20, 0.5 * a21 + g * c21, 0.5 * a22 + g * c22
    return a00, a01, a02, a10, a11, a12, a20, a21, a22


@njit(cache=True, parallel=True)
def residual_flow(y, where, pids, offsets, nbr, x0, active, vol, wgt, F, coef, yield_strain,
                  plastic_limit, creep, dt, rot, ep):
    """Plasticity of the zero-energy term, by the law of the strain's (elastic.py): per
    particle, the residual strain rho = sqrt(sum_j w |R^T e_ij - ep_ij|^2 / sum_j w |x_ij|^2)
    of its bonds (rest frame, R the fit's rotation); above the yield strain a share
    creep dt (rho - yield) / rho of the elastic residual flows into ep, whose norm is
    capped at the plastic limit. Without it the term, which never yields, would hold a
    plastic body to its rest shape."""
    for e in prange(pids.shape[0]):
        p = pids[e]
        if coef[p] == 0.0 or not yield_strain[p] < np.inf:
            continue
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = _polar_rotation(
            F[p, 0], F[p, 1], F[p, 2], F[p, 3], F[p, 4], F[p, 5], F[p, 6], F[p, 7], F[p, 8])
        rot[p, 0], rot[p, 1], rot[p, 2] = r00, r01, r02
        rot[p, 3], rot[p, 4], rot[p, 5] = r10, r11, r12
        rot[p, 6], rot[p, 7], rot[p, 8] = r20, r21, r22
        i = where[p]
        num = 0.0
        den = 0.0
        pn = 0.0
        for b in range(offsets[p], offsets[p + 1]):
            if not active[b]:
                continue
            jj = where[nbr[b]]
            w = vol[nbr[b]] * wgt[b]
            x00, x01, x02 = x0[0, b], x0[1, b], x0[2, b]
            e0 = F[p, 0] * x00 + F[p, 1] * x01 + F[p, 2] * x02 - (y[0, i] - y[0, jj])
            e1 = F[p, 3] * x00 + F[p, 4] * x01 + F[p, 5] * x02 - (y[1, i] - y[1, jj])
            e2 = F[p, 6] * x00 + F[p, 7] * x01 + F[p, 8] * x02 - (y[2, i] - y[2, jj])
            t0 = r00 * e0 + r10 * e1 + r20 * e2 - ep[0, b]  # R^T e - ep
            t1 = r01 * e0 + r11 * e1 + r21 * e2 - ep[1, b]
            t2 = r02 * e0 + r12 * e1 + r22 * e2 - ep[2, b]
            num += w * (t0 * t0 + t1 * t1 + t2 * t2)
            den += w * (x00 * x00 + x01 * x01 + x02 * x02)
        if den == 0.0:
            continue
        rho = math.sqrt(num / den)
        if rho <= yield_strain[p]:
            continue
        a = min(creep[p] * dt, 1.0) * (rho - yield_strain[p]) / rho
        for b in range(offsets[p], offsets[p + 1]):
            if not active[b]:
                continue
            jj = where[nbr[b]]
            x00, x01, x02 = x0[0, b], x0[1, b], x0[2, b]
            e0 = F[p, 0] * x00 + F[p, 1] * x01 + F[p, 2] * x02 - (y[0, i] - y[0, jj])
            e1 = F[p, 3] * x00 + F[p, 4] * x01 + F[p, 5] * x02 - (y[1, i] - y[1, jj])
            e2 = F[p, 6] * x00 + F[p, 7] * x01 + F[p, 8] * x02 - (y[2, i] - y[2, jj])
            ep[0, b] += a * (r00 * e0 + r10 * e1 + r20 * e2 - ep[0, b])
            ep[1, b] += a * (r01 * e0 + r11 * e1 + r21 * e2 - ep[1, b])
            ep[2, b] += a * (r02 * e0 + r12 * e1 + r22 * e2 - ep[2, b])
            pn += vol[nbr[b]] * wgt[b] * (ep[0, b] ** 2 + ep[1, b] ** 2 + ep[2, b] ** 2)
        pn = math.sqrt(pn / den)
        if pn > plastic_limit[p]:
            s = plastic_limit[p] / pn
            for b in range(offsets[p], offsets[p + 1]):
                for c in range(3):
                    ep[c, b] *= s
