"""Divergence-free SPH: the two pressure solves of Bender & Koschier 2015, 2017
("Divergence-Free SPH for Incompressible and Viscous Fluids", IEEE TVCG 2017,
Algorithms 2 and 3), in the number-density form of Mueller et al. 2005 that the
project uses for several rest densities (Solenthaler & Pajarola 2008 for the contrast).

Unknowns are the free liquid particles (``solve``). With delta_i = sum_j W_ij the number
density, a particle is at rest density when v0 delta_i = 1 (v0: the lattice volume; the
mass is rho0 v0, so this holds for every material at once). The pressure enters as
P_i = p_i / delta_i^2 (Pa m^6) with the symmetric pair force (fluid.py's)

    m_i a_i = - sum_{j solve} (P_i + P_j) grad W_ij - 2 P_i B_i,
    B_i = sum_{j not solve} grad W_ij + sum_{walls b} grad W_ib,

where walls and bodies take the liquid's own P_i (mirrored, Akinci et al. 2012: the
boundary of a multi-layer wall is a continuation of the liquid) and every body particle
j receives the reaction +2 P_i grad W_ij, so liquid-body pairs conserve momentum. The
density change rate is D delta_i / Dt = sum_j (v_i - v_j) . grad W_ij over particles and
walls. Bodies respond within the solve: after every update each body particle takes the
reaction of the liquid around it (elastic ones on their own, rigid ones through their
body's force and torque), so the next update sees them move; without that, a liquid
layer squeezed under a block pushed the block's particles as if they were walls and
threw them off at 2.5 m/s (measured on fig01_merge at its first melt). Keeping only
P_i's own effect on delta_i (DFSPH's approximation) gives

    d delta_i = - dt^2 P_i alpha_i,
    alpha_i = (F_i + 2 B_i) . (F_i + B_i) / m_i + sum_{j solve} |grad W_ij|^2 / m_j
              + sum_{j elastic} 2 |grad W_ij|^2 / m_j + sum_{j rigid} 2 |grad W_ij|^2 n_b / M_b,
    F_i = sum_{j solve} grad W_ij,

where a rigid body b of mass M_b touched by n_b liquid particles counts as M_b / n_b for
each of them (they push it at once; with the whole M_b the sum of their pushes
overshot and threw a wax cube 5 cm off its melt film),

so one Jacobi-style iteration sets P_i = e_i / (v0 dt^2 alpha_i) from the relative
error e_i and kicks the velocities with it:
- constant density: e_i = max(min(v0 delta_i - 1, cap) + v0 dt D delta_i/Dt, 0)
  (the predicted compression, the start-of-step part capped, see :func:`errors`; a
  free surface is not pulled together);
- divergence-free: e_i = max(v0 dt D delta_i/Dt, 0) for particles with at least
  ``nmin`` neighbours (SPlisHSPlasH's rule: surface particles are left alone).
Iterations stop when the mean of e over the unknowns is at most the tolerance and its
largest value at most a bound (solvers/dfsph.py).
"""

import numpy as np
from numba import njit, prange

from ..kernels import viscosity_lap
from .viscosity import pair_coefficient, wall_coefficient


@njit(cache=True, parallel=True)
def roles(body, movable, waiting, solve):
    """solve[i]: a free liquid particle, an unknown of the pressure solves."""
    for i in prange(body.shape[0]):
        solve[i] = body[i] < 0 and movable[i] and not waiting[i]


@njit(cache=True, parallel=True)
def factors(off, end, nbr, grad, boff, bend, bgrad, solve, movable, mass, rigid_id, share,
            bsum, wsum, inv_alpha):
    """B_i (bsum, 3 x N), the walls' share of it (wsum) and 1 / alpha_i (0 where alpha_i
    vanishes or i is no unknown). A body particle j takes the reaction 2 P_i grad W_ij
    within the solve: one that moves on its own (elastic) adds 2 |grad W_ij|^2 / m_j to
    alpha_i, one of rigid body b adds 2 |grad W_ij|^2 share_b (:func:`rigid_shares`)."""
    for i in prange(mass.shape[0]):
        f0 = f1 = f2 = 0.0
        b0 = b1 = b2 = 0.0
        sq = 0.0
        for k in range(np.uint64(off[i]), np.uint64(end[i])):
            j = nbr[k]
            g0, g1, g2 = grad[0, k], grad[1, k], grad[2, k]
            if solve[j]:
                f0 += g0
                f1 += g1
                f2 += g2
                sq += (g0 * g0 + g1 * g1 + g2 * g2) / mass[j]
            else:
                b0 += g0
                b1 += g1
                b2 += g2
                if movable[j]:
                    sq += 2.0 * (g0 * g0 + g1 * g1 + g2 * g2) / mass[j]
                elif rigid_id[j] >= 0:
                    sq += 2.0 * (g0 * g0 + g1 * g1 + g2 * g2) * share[rigid_id[j]]
        w0 = w1 = w2 = 0.0
        for k in range(np.uint64(boff[i]), np.uint64(bend[i])):
            w0 += bgrad[0, k]
            w1 += bgrad[1, k]
            w2 += bgrad[2, k]
        wsum[0, i], wsum[1, i], wsum[2, i] = w0, w1, w2
        b0 += w0
        b1 += w1
        b2 += w2
        bsum[0, i], bsum[1, i], bsum[2, i] = b0, b1, b2
        alpha = ((f0 + 2.0 * b0) * (f0 + b0) + (f1 + 2.0 * b1) * (f1 + b1)
                 + (f2 + 2.0 * b2) * (f2 + b2)) / mass[i] + sq
        # alpha is a sum of squares plus B.B terms; a lone particle's is 0
        inv_alpha[i] = 1.0 / alpha if (solve[i] and alpha > 1e-300) else 0.0


@njit(cache=True, parallel=True)
def errors(off, end, nbr, grad, v, solve, wsum, delta, inv_alpha, count, nmin, v0, dt,
           divergence, cap, err, P):
    """The relative error e_i of every unknown (constant density or, with
    ``divergence``, divergence-free; see the module docstring) and the pressure P_i
    that removes it. Returns the mean and the largest e over the unknowns.

    The compression a particle already has at the start of the step enters the
    constant-density error only up to ``cap``: a particle that becomes an unknown while
    compressed (a solid that melts where it pressed into a wall or a body through
    the contact pressure) would otherwise be pushed out of it within one step, at
    (compression x spacing / dt), which we measured to throw melting particles out of the
    container; beyond the cap the overlap is relaxed over several steps."""
    n = solve.shape[0]
    inv = 1.0 / (v0 * dt * dt)
    for i in prange(n):
        e = 0.0
        if solve[i]:
            vx, vy, vz = v[0, i], v[1, i], v[2, i]
            # D delta / Dt over every neighbour, bodies with their present velocities
            d = vx * wsum[0, i] + vy * wsum[1, i] + vz * wsum[2, i]
            for k in range(np.uint64(off[i]), np.uint64(end[i])):
                j = nbr[k]
                d += ((vx - v[0, j]) * grad[0, k] + (vy - v[1, j]) * grad[1, k]
                      + (vz - v[2, j]) * grad[2, k])
            if divergence:
                e = max(v0 * dt * d, 0.0) if count[i] >= nmin else 0.0
            else:
                e = max(min(v0 * delta[i] - 1.0, cap) + v0 * dt * d, 0.0)
        err[i] = e
        P[i] = e * inv * inv_alpha[i]
    acc = 0.0
    worst = 0.0
    m = 0
    for i in range(n):
        if solve[i]:
            acc += err[i]
            worst = max(worst, err[i])
            m += 1
    return (acc / m if m else 0.0), worst


@njit(cache=True, parallel=True)
def kick(off, end, nbr, grad, solve, bsum, mass, P, dt, v, total):
    """v_i += dt a_i with m_i a_i = -sum_{j solve} (P_i + P_j) grad W_ij - 2 P_i B_i, for the
    unknowns; total += P (the pressure of the whole solve)."""
    for i in prange(solve.shape[0]):
        if not solve[i]:
            continue
        pi = P[i]
        f0 = 2.0 * pi * bsum[0, i]
        f1 = 2.0 * pi * bsum[1, i]
        f2 = 2.0 * pi * bsum[2, i]
        for k in range(np.uint64(off[i]), np.uint64(end[i])):
            j = nbr[k]
            if solve[j]:
                s = pi + P[j]
                f0 += s * grad[0, k]
                f1 += s * grad[1, k]
                f2 += s * grad[2, k]
        c = dt / mass[i]
        v[0, i] -= c * f0
        v[1, i] -= c * f1
        v[2, i] -= c * f2
        total[i] += pi


@njit(cache=True, parallel=True)
def reaction(off, end, nbr, grad, solve, mass, P, acc):
    """acc_b = (1/m_b) sum_{i solve} 2 P_i grad_i W_ib, the liquid's push on every other
    particle b (from b's own row: grad_b W_bi = -grad_i W_ib); 0 for the unknowns."""
    for b in prange(solve.shape[0]):
        f0 = f1 = f2 = 0.0
        if not solve[b]:
            for k in range(np.uint64(off[b]), np.uint64(end[b])):
                i = nbr[k]
                if solve[i]:
                    s = -2.0 * P[i]
                    f0 += s * grad[0, k]
                    f1 += s * grad[1, k]
                    f2 += s * grad[2, k]
        im = 1.0 / mass[b]
        acc[0, b], acc[1, b], acc[2, b] = f0 * im, f1 * im, f2 * im


@njit(cache=True, parallel=True)
def non_pressure(x, v, off, end, nbr, grad, boff, bend, bnbr, bgrad, bx, mass, vol, pd, mu, body,
                 shield, solve, h, v0, wall_friction, gravity, implicit, acc):
    """Gravity, viscosity (Mueller 2003, Eq. 8, as fluid.forces) and the contact pressure
    between bodies (the equation of state's P = pd, only on pairs of which neither is an
    unknown: bodies against bodies and walls, which the solves do not see) -> acc. With
    ``implicit`` the viscosity of pairs with an unknown (and the unknowns' wall friction)
    is left to sim/fluid/viscosity.py."""
    for i in prange(mass.shape[0]):
        xi, yi, zi = x[0, i], x[1, i], x[2, i]
        vxi, vyi, vzi = v[0, i], v[1, i], v[2, i]
        bi = body[i]
        si = shield[i]
        f0 = f1 = f2 = 0.0
        for k in range(np.uint64(off[i]), np.uint64(end[i])):
            j = nbr[k]
            keep = 1.0 if (bi < 0 or body[j] != bi) else 1.0 - min(si, shield[j])
            d0, d1, d2 = xi - x[0, j], yi - x[1, j], zi - x[2, j]
            r = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            fv = pair_coefficient(mu[i], mu[j], vol[i], vol[j]) * viscosity_lap(r, h) * keep
            if implicit and (solve[i] or solve[j]):
                fv = 0.0
            f0 += fv * (v[0, j] - vxi)
            f1 += fv * (v[1, j] - vyi)
            f2 += fv * (v[2, j] - vzi)
            if not (solve[i] or solve[j]):
                fp = (pd[i] + pd[j]) * keep
                f0 -= fp * grad[0, k]
                f1 -= fp * grad[1, k]
                f2 -= fp * grad[2, k]
        for k in range(np.uint64(boff[i]), np.uint64(bend[i])):
            j = bnbr[k]
            d0, d1, d2 = xi - bx[0, j], yi - bx[1, j], zi - bx[2, j]
            r = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            fv = wall_coefficient(wall_friction, mu[i], v0, vol[i]) * viscosity_lap(r, h)
            if implicit and solve[i]:
                fv = 0.0
            f0 -= fv * vxi
            f1 -= fv * vyi
            f2 -= fv * vzi
            if not solve[i]:
                fp = 2.0 * pd[i]
                f0 -= fp * bgrad[0, k]
                f1 -= fp * bgrad[1, k]
                f2 -= fp * bgrad[2, k]
        im = 1.0 / mass[i]
        acc[0, i] = f0 * im + gravity[0]
        acc[1, i] = f1 * im + gravity[1]
        acc[2, i] = f2 * im + gravity[2]


@njit(cache=True, parallel=True)
def solved_pressure(solve, P, pd):
    """pd = P for the unknowns (the constant-density solve's factor, as the equation of
    state's pd of the other particles; the next contact pass reads it)."""
    for i in prange(solve.shape[0]):
        if solve[i]:
            pd[i] = P[i]


@njit(cache=True, parallel=True)
def frame_pressure(solve, kappa_v, kappa, delta, dt, restart, window, p, p_sum):
    """The pressure of the step, averaged over the frame: p_sum += dt p_step (Pa s, from 0
    when ``restart``) and p = p_sum / window, with ``window`` the time since the last frame,
    this step's dt included.

    An unknown's p_step is the pressure both solves applied over the step,
    (kappa_v / dt + kappa / dt^2) delta^2: the factors P = p / delta^2 of the
    divergence-free and the constant-density solve (stored as P dt and P dt^2), each
    applied as a kick -dt grad p / rho through the pair force, so their sum is the p
    whose gradient gave the step's pressure impulse. The other particles' p_step is the
    equation of state's contact pressure already in p. Averaged, because a step's own
    pressure is not the physical one: at the default density tolerance the Jacobi solves
    let a resting column sag for several steps and push it back in one (measured at the
    floor of a resting column: 0.2 to 4.6 rho0 g H from step to step at dt 1 ms, a cycle
    of ~10 steps); their mean over the frame is the pressure whose gradient gave the
    frame's pressure impulse, and it does not depend on dt (tests/test_dfsph_pressure.py)."""
    w = 1.0 / window
    for i in prange(solve.shape[0]):
        if solve[i]:
            d2 = delta[i] * delta[i]
            step = (kappa_v[i] / dt + kappa[i] / (dt * dt)) * d2
        else:
            step = p[i]
        acc = dt * step if restart else p_sum[i] + dt * step
        p_sum[i] = acc
        p[i] = acc * w


@njit(cache=True)
def compression(solve, delta, v0):
    """(mean, max) over the unknowns of max(v0 delta - 1, 0): the density error left."""
    total = 0.0
    worst = 0.0
    m = 0
    for i in range(solve.shape[0]):
        if solve[i]:
            e = max(v0 * delta[i] - 1.0, 0.0)
            total += e
            worst = max(worst, e)
            m += 1
    return (total / m if m else 0.0), worst


@njit(cache=True, parallel=True)
def free_acceleration(a, movable):
    """max |a_i| over the particles that move on their own (not those of rigid bodies,
    whose pair forces inside the body cancel: RigidBodies.max_acceleration bounds them,
    nor held ones, whose reactions move nothing)."""
    worst = 0.0
    for i in prange(a.shape[1]):
        if movable[i]:
            worst = max(worst, a[0, i] ** 2 + a[1, i] ** 2 + a[2, i] ** 2)
    return np.sqrt(worst)


@njit(cache=True)
def free_solids(body, movable, rigid_id):
    """True when a body particle can move (an elastic one, or one of a rigid body)."""
    for i in range(body.shape[0]):
        if body[i] >= 0 and (movable[i] or rigid_id[i] >= 0):
            return True
    return False


@njit(cache=True)
def free_elastic(body, movable, waiting):
    """True when an elastic (bonded, individually moving) particle exists."""
    for i in range(body.shape[0]):
        if body[i] >= 0 and movable[i] and not waiting[i]:
            return True
    return False


@njit(cache=True, parallel=True)
def body_contacts(off, end, nbr, boff, bend, body, movable, rigid_id, driven, solve, touch):
    """Whether a body that can move meets a wall or another body (not liquid): then the
    contact pressure of the equation of state acts and bounds the step. A kinematic body
    (``driven``, per rigid body) does not count: it follows its path whatever pushes it,
    and a body that can move which it touches counts on its own (the pairs are
    symmetric). touch (N,) is scratch; returns any(touch)."""
    for i in prange(body.shape[0]):
        t = False
        bi = body[i]
        r = rigid_id[i]
        if bi >= 0 and (movable[i] or (r >= 0 and not driven[r])):
            t = bend[i] > boff[i]
            for k in range(np.uint64(off[i]), np.uint64(end[i])):
                j = nbr[k]
                if not solve[j] and body[j] != bi:
                    t = True
        touch[i] = t
    for i in range(touch.shape[0]):
        if touch[i]:
            return True
    return False


@njit(cache=True)
def rigid_shares(off, end, nbr, solve, rigid_id, body_mass, seen, count, share):
    """share_b = n_b / M_b: the liquid particles n_b that touch rigid body b (of mass
    M_b) push it at once within an update, so each sees the body respond as if its
    mass were M_b / n_b (1/kg; seen, count: (B,) scratch)."""
    seen[:] = -1
    count[:] = 0
    for i in range(solve.shape[0]):
        if not solve[i]:
            continue
        for k in range(np.uint64(off[i]), np.uint64(end[i])):
            b = rigid_id[nbr[k]]
            if b >= 0 and seen[b] != i:
                seen[b] = i
                count[b] += 1
    for b in range(share.shape[0]):
        share[b] = count[b] / body_mass[b]
