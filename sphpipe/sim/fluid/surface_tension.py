"""Surface tension and adhesion of liquids (Akinci, Akinci, Teschner 2013, "Versatile
Surface Tension and Adhesion for SPH Fluids", ACM TOG 32(6), as SPlisHSPlasH's
SurfaceTension_Akinci2013), for both pressure solvers.

Between liquid particles i, j (gamma_ij the mean of their materials' ``surface_tension``),
Eqs. 1, 4-6 of the paper:

    n_i      = h sum_{j liquid} V_j grad W_ij                      (a surface normal)
    F_ij     = -gamma_ij K_ij ( m_i m_j C(r) x_ij / r  +  m_ij (n_i - n_j) )
    K_ij     = (rho0_i + rho0_j) / (rho_i + rho_j)                 (stronger at the surface)

cohesion (C: kernels.cohesion, attractive beyond 0.28 h) and curvature minimisation. Between
a liquid particle i and a wall or solid particle k (beta the liquid's ``adhesion``), Eq. 7:

    F_ik     = -beta m_i Psi_k A(r) x_ik / r,   Psi_k = rho0_i v0  (kernels.adhesion)

Every pair force is antisymmetric (m_ij is the mean mass where the paper, with one mass,
has m_i), so linear momentum is conserved to round-off: solid particles take the opposite
of the adhesion they exert (rigid bodies through their particles' forces), walls rest.

The forces act on the liquid phase: a melting material pulls together once its particles
are liquid. They are added to the non-pressure accelerations, so the time step's force bound
sees them; ``SurfaceTension.bound`` adds the bound of their stiffness while they act.
"""

import math

import numpy as np
from numba import njit, prange

from ...phases import ELASTIC, LIQUID, RIGID
from ..effect import Effect
from ..kernels import adhesion, cohesion, wendland_dr
from ..model import lattice_distances
from ..registry import SCRATCH, SOLVER


@njit(cache=True, parallel=True)
def normals(off, end, nbr, grad, vol, phase, h, nrm):
    """n_i = h sum_{j liquid} V_j grad_i W_ij for liquid particles i (0 elsewhere)."""
    for i in prange(phase.shape[0]):
        n0 = n1 = n2 = 0.0
        if phase[i] == LIQUID:
            for k in range(np.uint64(off[i]), np.uint64(end[i])):
                j = nbr[k]
                if phase[j] == LIQUID:
                    n0 += vol[j] * grad[0, k]
                    n1 += vol[j] * grad[1, k]
                    n2 += vol[j] * grad[2, k]
        nrm[0, i], nrm[1, i], nrm[2, i] = h * n0, h * n1, h * n2


@njit(cache=True, parallel=True)
def forces(x, off, end, nbr, boff, bend, bnbr, bx, mass, rho, rest_rho, phase, material,
           gamma, beta, nrm, h, v0, acc):
    """acc += the cohesion, curvature and adhesion accelerations (module docstring)."""
    for i in prange(phase.shape[0]):
        pi = phase[i]
        liquid = pi == LIQUID
        if not (liquid or pi == ELASTIC or pi == RIGID):
            continue
        gi = gamma[material[i]]
        bi = beta[material[i]]
        xi, yi, zi = x[0, i], x[1, i], x[2, i]
        f0 = f1 = f2 = 0.0
        for k in range(np.uint64(off[i]), np.uint64(end[i])):
            j = nbr[k]
            pj = phase[j]
            d0, d1, d2 = xi - x[0, j], yi - x[1, j], zi - x[2, j]
            r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            if r < 1e-9 * h:
                continue
            s = 0.0   # the pull along x_ij
            if liquid and pj == LIQUID:
                g = 0.5 * (gi + gamma[material[j]])
                if g > 0.0:
                    kij = g * (rest_rho[i] + rest_rho[j]) / (rho[i] + rho[j])
                    s = -kij * mass[i] * mass[j] * cohesion(r, h) / r
                    mm = kij * 0.5 * (mass[i] + mass[j])
                    f0 -= mm * (nrm[0, i] - nrm[0, j])
                    f1 -= mm * (nrm[1, i] - nrm[1, j])
                    f2 -= mm * (nrm[2, i] - nrm[2, j])
            elif liquid and (pj == ELASTIC or pj == RIGID):
                s = -bi * mass[i] * rest_rho[i] * v0 * adhesion(r, h) / r
            elif not liquid and pj == LIQUID:
                # the solid's share: the opposite of the adhesion it exerts on j
                s = -beta[material[j]] * mass[j] * rest_rho[j] * v0 * adhesion(r, h) / r
            f0 += s * d0
            f1 += s * d1
            f2 += s * d2
        if liquid and bi > 0.0:
            sb = -bi * mass[i] * rest_rho[i] * v0
            for k in range(np.uint64(boff[i]), np.uint64(bend[i])):
                j = bnbr[k]
                d0, d1, d2 = xi - bx[0, j], yi - bx[1, j], zi - bx[2, j]
                r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                if r >= 1e-9 * h:
                    s = sb * adhesion(r, h) / r
                    f0 += s * d0
                    f1 += s * d1
                    f2 += s * d2
        im = 1.0 / mass[i]
        acc[0, i] += f0 * im
        acc[1, i] += f1 * im
        acc[2, i] += f2 * im


@njit(cache=True)
def any_acting(phase, material, acting):
    """Whether a liquid particle of a material with cohesion or adhesion exists: every
    force of :func:`forces` has one at its end (a solid only takes the reaction)."""
    for i in range(phase.shape[0]):
        if phase[i] == LIQUID and acting[material[i]]:
            return True
    return False


class SurfaceTension(Effect):
    """The effect over a run: the materials' gamma and beta, a normal buffer, and the
    step bound of the forces' stiffness. ``enabled`` is False when no material sets either
    key: then nothing is allocated and the solvers skip the pass."""

    # per-particle arrays (sim/registry.py): the step's surface normals
    PARTICLE_ARRAYS = {"nrm": (SOLVER, SCRATCH)}

    name = "surface_tension"

    # symplectic Euler is stable for omega dt < 2 on a spring; the bound keeps omega dt <= 0.5
    OMEGA_DT = 0.5

    def __init__(self, model, n):
        mats = model.materials
        self.gamma = (np.zeros(len(mats.names)) if mats.surface_tension is None
                      else np.asarray(mats.surface_tension, dtype=np.float64))
        self.beta = (np.zeros(len(mats.names)) if mats.adhesion is None
                     else np.asarray(mats.adhesion, dtype=np.float64))
        self.enabled = bool(self.gamma.max(initial=0.0) > 0.0 or self.beta.max(initial=0.0) > 0.0)
        self.nrm = np.zeros((3, n if self.enabled else 0))
        self.acting = (self.gamma > 0.0) | (self.beta > 0.0)
        self.dt_bound = math.inf
        if self.enabled:
            self.dt_bound = self.OMEGA_DT / math.sqrt(self.stiffness(model))

    def bounds(self, ctx):
        """``tension``: the forces' stiffness bound while a cohesive liquid exists."""
        b = self.bound(ctx.state)
        return {"tension": b} if math.isfinite(b) else {}

    def forces(self, ctx, acc):
        """acc += cohesion, curvature and adhesion over the step's pair list."""
        if self.enabled:
            self.add(ctx.state, ctx.pair_list(), ctx.walls, ctx.model, acc)

    def bound(self, state):
        """The step bound of this step (s): ``dt_bound`` while a liquid particle of a
        material with cohesion or adhesion exists, else none (inf): a wax block with
        surface tension bounds no step until it melts (on fig10 at full scale the bound,
        0.23 ms, held every step of the first 0.1 s, before anything melted)."""
        if self.enabled and any_acting(state.phase, state.material, self.acting):
            return self.dt_bound
        return math.inf

    def stiffness(self, model):
        """The largest stiffness per unit mass (1/s^2) the forces give a particle on the
        initial lattice, taken as an upper bound: the heaviest liquid, every lattice
        neighbour at the steepest slope of its profile. Cohesion: gamma m sum_j |C'(r_j)|;
        curvature: gamma h v0 sum_j (|W''| + 2 |W'| / r) (the change of n with a
        neighbour's position, with Wendland's W); adhesion: beta rho0 v0 sum_j of A's chord
        slope A(3h/4) / (h/4) over the neighbours in its shell h/2 < r < h."""
        m, h, s = model.materials, model.h, model.spacing
        r = lattice_distances(s, h)
        r = r[(r > 0.0) & (r < h)]
        q = np.linspace(1e-6, 1.0 - 1e-6, 4001) * h
        c = np.array([cohesion(v, h) for v in q])
        c_slope = float(np.abs(np.diff(c) / np.diff(q)).max())
        eps = 1e-6 * h
        w1 = np.array([wendland_dr(v, h) for v in r])
        w2 = np.array([(wendland_dr(v + eps, h) - wendland_dr(v - eps, h)) / (2 * eps) for v in r])
        mass = float((m.rest_density * model.v0).max())
        k = self.gamma.max() * (mass * c_slope * len(r)
                                + h * model.v0 * float(np.sum(np.abs(w2) + 2 * np.abs(w1) / r)))
        shell = np.count_nonzero(r > 0.5 * h)
        k += (self.beta.max() * float(m.rest_density.max()) * model.v0
              * shell * adhesion(0.75 * h, h) / (0.25 * h))
        return k

    def add(self, state, nl, walls, model, acc):
        """acc += the forces at the current positions, over the neighbour list ``nl``
        (state.vol and state.rho of this step)."""
        if not self.enabled:
            return
        st = state
        normals(nl.off, nl.end, nl.nbr, nl.grad, st.vol, st.phase, model.h, self.nrm)
        forces(st.x, nl.off, nl.end, nl.nbr, nl.boff, nl.bend, nl.bnbr, walls.x, st.mass,
               st.rho, st.rest_rho, st.phase, st.material, self.gamma, self.beta, self.nrm,
               model.h, model.v0, acc)
