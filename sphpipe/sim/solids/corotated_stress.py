"""The corotated material's per-particle kernels (Kugelstadt et al. 2021; used by
sim/solids/corotated.py): the rotation R of each deformation gradient F, the corotated
stress and energy, and the stress increment of the backward-Euler solve with R's own
turn (rotation_sensitivity)."""

import math

import numpy as np
from numba import njit, prange

from ..linalg import sym3_adjugate


@njit(cache=True, inline="always")
def _quat_matrix(q0, q1, q2, q3):
    """Rotation matrix of the unit quaternion (w, x, y, z), row-major."""
    return (1.0 - 2.0 * (q2 * q2 + q3 * q3), 2.0 * (q1 * q2 - q0 * q3), 2.0 * (q1 * q3 + q0 * q2),
            2.0 * (q1 * q2 + q0 * q3), 1.0 - 2.0 * (q1 * q1 + q3 * q3), 2.0 * (q2 * q3 - q0 * q1),
            2.0 * (q1 * q3 - q0 * q2), 2.0 * (q2 * q3 + q0 * q1), 1.0 - 2.0 * (q1 * q1 + q2 * q2))


@njit(cache=True, parallel=True)
def rotations(pids, F, quat, iterations, R):
    """R (N, 9) of each F (N, 9) by pid, the rotation that maximises tr(R^T F) (that of
    the polar decomposition F = R S for det F > 0; the nearest one for an inverted F):
    Newton's method on the rotation (Kugelstadt et al. 2018, "Fast Corotated FEM using
    Operator Splitting", the analytic polar decomposition), from the quaternions ``quat``
    (N, 4: w, x, y, z), which it updates (the next call's warm start): with B = R^T F, the
    gradient of tr(R^T F) in a turn theta about R's own axes is -g, g = (B12 - B21, B20 -
    B02, B01 - B10), its Hessian -H, H = tr(B) I - sym(B), and the step theta = -H^-1 g
    (Mueller et al. 2016's gradient step -g / |tr B| where H is not positive definite,
    far from the maximum)."""
    for e in prange(pids.shape[0]):
        p = pids[e]
        q0, q1, q2, q3 = quat[p, 0], quat[p, 1], quat[p, 2], quat[p, 3]
        for _ in range(iterations):
            r = _quat_matrix(q0, q1, q2, q3)
            # B = R^T F
            b00 = r[0] * F[p, 0] + r[3] * F[p, 3] + r[6] * F[p, 6]
            b01 = r[0] * F[p, 1] + r[3] * F[p, 4] + r[6] * F[p, 7]
            b02 = r[0] * F[p, 2] + r[3] * F[p, 5] + r[6] * F[p, 8]
            b10 = r[1] * F[p, 0] + r[4] * F[p, 3] + r[7] * F[p, 6]
            b11 = r[1] * F[p, 1] + r[4] * F[p, 4] + r[7] * F[p, 7]
            b12 = r[1] * F[p, 2] + r[4] * F[p, 5] + r[7] * F[p, 8]
            b20 = r[2] * F[p, 0] + r[5] * F[p, 3] + r[8] * F[p, 6]
            b21 = r[2] * F[p, 1] + r[5] * F[p, 4] + r[8] * F[p, 7]
            b22 = r[2] * F[p, 2] + r[5] * F[p, 5] + r[8] * F[p, 8]
            g0, g1, g2 = b12 - b21, b20 - b02, b01 - b10
            h00, h11, h22 = b11 + b22, b00 + b22, b00 + b11
            h01, h02, h12 = -0.5 * (b01 + b10), -0.5 * (b02 + b20), -0.5 * (b12 + b21)
            # adj(H) g / det H
            a00, a01, a02, a11, a12, a22, det = sym3_adjugate(h00, h01, h02, h11, h12, h22)
            if h00 > 0.0 and a22 > 0.0 and det > 1e-12:  # H positive definite: Newton
                t0 = -(a00 * g0 + a01 * g1 + a02 * g2) / det
                t1 = -(a01 * g0 + a11 * g1 + a12 * g2) / det
                t2 = -(a02 * g0 + a12 * g1 + a22 * g2) / det
            else:  # far from the maximum: Mueller et al. 2016's gradient step
                c = 1.0 / (abs(b00 + b11 + b22) + 1e-9)
                t0, t1, t2 = -c * g0, -c * g1, -c * g2
            ang = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            if ang < 1e-15:
                break
            if ang > 1.0:  # at most a radian a step
                t0, t1, t2, ang = t0 / ang, t1 / ang, t2 / ang, 1.0
            sh = math.sin(0.5 * ang) / ang
            c0, c1, c2, c3 = math.cos(0.5 * ang), t0 * sh, t1 * sh, t2 * sh
            # q <- q (turn theta about R's own axes)
            n0 = q0 * c0 - q1 * c1 - q2 * c2 - q3 * c3
            n1 = q0 * c1 + q1 * c0 + q2 * c3 - q3 * c2
            n2 = q0 * c2 - q1 * c3 + q2 * c0 + q3 * c1
            n3 = q0 * c3 + q1 * c2 - q2 * c1 + q3 * c0
            nn = 1.0 / math.sqrt(n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3)
            q0, q1, q2, q3 = n0 * nn, n1 * nn, n2 * nn, n3 * nn
        quat[p, 0], quat[p, 1], quat[p, 2], quat[p, 3] = q0, q1, q2, q3
        r = _quat_matrix(q0, q1, q2, q3)
        for k in range(9):
            R[p, k] = r[k]


@njit(cache=True, parallel=True)
def corotated_stress(pids, F, R, shear, lam, P):
    """P = 2 G (F - R) + lam (tr(R^T F) - 3) R per pid: the corotated first Piola-Kirchhoff
    stress at F with the rotation R."""
    for e in prange(pids.shape[0]):
        p = pids[e]
        t = 0.0
        for k in range(9):
            t += R[p, k] * F[p, k]
        s = lam[p] * (t - 3.0)
        g = 2.0 * shear[p]
        for k in range(9):
            P[p, k] = g * (F[p, k] - R[p, k]) + s * R[p, k]


@njit(cache=True, parallel=True)
def strain_energy(pids, F, R, shear, lam, strain, energy):
    """The frames' von Mises equivalent of the Green strain (F^T F - I) / 2, as the
    explicit path's (elastic.strain_stress), and the corotated energy density G |F - R|^2
    + lam / 2 (tr(R^T F) - 3)^2 (J/m^3), per pid."""
    for e in prange(pids.shape[0]):
        p = pids[e]
        f = F[p]
        exx = 0.5 * (f[0] * f[0] + f[3] * f[3] + f[6] * f[6] - 1.0)
        eyy = 0.5 * (f[1] * f[1] + f[4] * f[4] + f[7] * f[7] - 1.0)
        ezz = 0.5 * (f[2] * f[2] + f[5] * f[5] + f[8] * f[8] - 1.0)
        exy = 0.5 * (f[0] * f[1] + f[3] * f[4] + f[6] * f[7])
        eyz = 0.5 * (f[1] * f[2] + f[4] * f[5] + f[7] * f[8])
        ezx = 0.5 * (f[2] * f[0] + f[5] * f[3] + f[8] * f[6])
        tr = (exx + eyy + ezz) / 3.0
        strain[p] = math.sqrt(2.0 / 3.0 * ((exx - tr) ** 2 + (eyy - tr) ** 2 + (ezz - tr) ** 2
                                           + 2.0 * (exy * exy + eyz * eyz + ezx * ezx)))
        d2 = 0.0
        t = 0.0
        for k in range(9):
            d2 += (f[k] - R[p, k]) ** 2
            t += R[p, k] * f[k]
        energy[p] = shear[p] * d2 + 0.5 * lam[p] * (t - 3.0) ** 2


@njit(cache=True, inline="always")
def _sym3_eigen(m, vecs):
    """Eigenvalues of the symmetric 3 x 3 ``m`` (overwritten: its diagonal holds them on
    return) and their eigenvectors as the columns of ``vecs``: cyclic Jacobi rotations,
    to round-off in a few sweeps."""
    for i in range(3):
        for j in range(3):
            vecs[i, j] = 1.0 if i == j else 0.0
    for _ in range(12):
        off = m[0, 1] ** 2 + m[0, 2] ** 2 + m[1, 2] ** 2
        if off < 1e-30 * (m[0, 0] ** 2 + m[1, 1] ** 2 + m[2, 2] ** 2) + 1e-300:
            break
        for p, q in ((0, 1), (0, 2), (1, 2)):
            if m[p, q] == 0.0:
                continue
            theta = (m[q, q] - m[p, p]) / (2.0 * m[p, q])
            t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
            c = 1.0 / math.sqrt(t * t + 1.0)
            sn = t * c
            for k in range(3):  # m <- m J
                mkp, mkq = m[k, p], m[k, q]
                m[k, p], m[k, q] = c * mkp - sn * mkq, sn * mkp + c * mkq
            for k in range(3):  # m <- J^T m
                mpk, mqk = m[p, k], m[q, k]
                m[p, k], m[q, k] = c * mpk - sn * mqk, sn * mpk + c * mqk
            for k in range(3):
                vkp, vkq = vecs[k, p], vecs[k, q]
                vecs[k, p], vecs[k, q] = c * vkp - sn * vkq, sn * vkp + c * vkq


@njit(cache=True, parallel=True)
def rotation_sensitivity(pids, F, R, B):
    """B (N, 9) per pid: the map from a = axial(R^T dF - dF^T R) to the turn omega of R
    under dF (dR = R [omega]x). From F = R S: (tr(S) I - S) omega = a (McAdams et al.
    2011, "Efficient elasticity for character skinning with contact and collisions",
    Sifakis & Barbic 2012 notes), so B = (tr(S) I - S)^-1, whose eigenvalues are
    1 / (s_j + s_k) over the pairs of S's eigenvalues. In the stiffness 2 G (dF - dR) the
    twist modes then have the eigenvalues 2 G (1 - 2 / (s_j + s_k)), negative where a
    pair is compressed (s_j + s_k < 2): those are clamped to 0 (B's eigenvalue 1 / 2;
    Smith et al. 2019, "Analytic eigensystems for isotropic distortion energies"), so the
    system stays positive semi-definite for conjugate gradients."""
    for e in prange(pids.shape[0]):
        p = pids[e]
        m = np.empty((3, 3))
        vecs = np.empty((3, 3))
        for i in range(3):
            for j in range(3):  # S = R^T F, symmetrised
                sij = 0.0
                sji = 0.0
                for k in range(3):
                    sij += R[p, 3 * k + i] * F[p, 3 * k + j]
                    sji += R[p, 3 * k + j] * F[p, 3 * k + i]
                m[i, j] = 0.5 * (sij + sji)
        _sym3_eigen(m, vecs)
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        inv = (1.0 / max(tr - m[0, 0], 2.0), 1.0 / max(tr - m[1, 1], 2.0),
               1.0 / max(tr - m[2, 2], 2.0))
        for i in range(3):
            for j in range(3):
                B[p, 3 * i + j] = (vecs[i, 0] * inv[0] * vecs[j, 0] + vecs[i, 1] * inv[1]
                                   * vecs[j, 1] + vecs[i, 2] * inv[2] * vecs[j, 2])


@njit(cache=True, parallel=True)
def corotated_increment(pids, dF, R, B, modulus, lam, a, dP):
    """dP = a (2 G' (dF - dR) + lam tr(R^T dF) R) per pid (G' = ``modulus``, G + eta / dt
    in the step's system; a = dt^2): the corotated stress's change under dF, with R's
    own change dR = R [B axial(R^T dF - dF^T R)]x (rotation_sensitivity). A turn of the
    particle's neighbourhood then costs nothing, as in the energy; with R held instead
    (B = 0, the stretch factor's matrix) local turns, a bending bar's, are resisted by
    the stretch stiffness (tests/test_corotated.py: a cantilever's period 1.47 times
    too long).
    lam (tr S - 3) dR, the volume term's own share of dR, is left out (Gauss-Newton: it
    is of the order of the volume strain and may be negative)."""
    for e in prange(pids.shape[0]):
        p = pids[e]
        t = 0.0
        for k in range(9):
            t += R[p, k] * dF[p, k]
        # W = R^T dF; a = axial(W - W^T) = (W21 - W12, W02 - W20, W10 - W01)
        w01 = R[p, 0] * dF[p, 1] + R[p, 3] * dF[p, 4] + R[p, 6] * dF[p, 7]
        w10 = R[p, 1] * dF[p, 0] + R[p, 4] * dF[p, 3] + R[p, 7] * dF[p, 6]
        w02 = R[p, 0] * dF[p, 2] + R[p, 3] * dF[p, 5] + R[p, 6] * dF[p, 8]
        w20 = R[p, 2] * dF[p, 0] + R[p, 5] * dF[p, 3] + R[p, 8] * dF[p, 6]
        w12 = R[p, 1] * dF[p, 2] + R[p, 4] * dF[p, 5] + R[p, 7] * dF[p, 8]
        w21 = R[p, 2] * dF[p, 1] + R[p, 5] * dF[p, 4] + R[p, 8] * dF[p, 7]
        a0, a1, a2 = w21 - w12, w02 - w20, w10 - w01
        o0 = B[p, 0] * a0 + B[p, 1] * a1 + B[p, 2] * a2
        o1 = B[p, 3] * a0 + B[p, 4] * a1 + B[p, 5] * a2
        o2 = B[p, 6] * a0 + B[p, 7] * a1 + B[p, 8] * a2
        s = a * lam[p] * t
        g = 2.0 * a * modulus[p]
        for i in range(3):
            # dR = R [o]x: row i of R times the skew matrix of o
            r0, r1, r2 = R[p, 3 * i], R[p, 3 * i + 1], R[p, 3 * i + 2]
            d0 = r1 * o2 - r2 * o1
            d1 = r2 * o0 - r0 * o2
            d2 = r0 * o1 - r1 * o0
            dP[p, 3 * i] = g * (dF[p, 3 * i] - d0) + s * r0
            dP[p, 3 * i + 1] = g * (dF[p, 3 * i + 1] - d1) + s * r1
            dP[p, 3 * i + 2] = g * (dF[p, 3 * i + 2] - d2) + s * r2
