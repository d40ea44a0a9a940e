"""Heat diffusion: Solenthaler et al. 2007 §Phase Changes, "Temperature Effects", Eq. 21.

The paper writes dT_i/dt = c sum_j m_j (T_j - T_i) / rho_j lap W(r_ij, h), integrated
with explicit Euler. Beyond the paper (said here because it matters): the kernel's own
Laplacian changes sign inside its support for every smooth kernel, so heat can flow
from cold to hot between some pairs and the sum is noisy on disordered particles. We use
Brookshaw's (1985) form, which needs only the first derivative and has a positive weight
for every pair (Cleary & Monaghan 1999, the SPH heat conduction that [SAC*99] builds on):

    lap T_i ~ 2 sum_j V_j (T_j - T_i) F_ij,       F_ij = -W'(r_ij) / r_ij >= 0

with the density kernel W (Wendland C2) and V_j = 1 / delta_j the particle volume of the
number-density formulation (fluid.py), times a lattice factor (:func:`laplacian_factor`,
1.05 at h = 2 s) that makes the sum exact for quadratic fields. As heat exchange,

    m_i dT_i/dt = sum_j K_ij (T_j - T_i),   K_ij = c_ij (m_i V_j + m_j V_i) F_ij,

which is Brookshaw's sum for equal particles and symmetric (K_ij = K_ji) for any, so
the total heat sum_i m_i T_i is conserved exactly by every explicit Euler step (equal
specific heat for all materials, as the paper's single c implies). Between materials
c_ij is the harmonic mean 2 c_i c_j / (c_i + c_j) of their diffusion constants (the
series conductance of Cleary & Monaghan 1999), so an insulator (c = 0) passes no heat.

Heat sources: wall particles inside a heat source's box, while it is on, exchange heat
with the particles near them as particles at the source temperature would (K_ib =
2 c_i m_i V_b F_ib); other walls are adiabatic. Held (fixed) particles inside an active
source box are set to its temperature. Other effects add their own dT/dt to the pass
through their ``heating`` hook (sim/effect.py): the air's cooling of the free surface is
one (sim/thermal/cooling.py).

Stability (explicit Euler): by Gershgorin the largest decay rate is at most
2 max_i sum_j K_ij / m_i ~ 56 c / h^2 on a lattice (the integral of F over the support is
14 / h^2 for Wendland C2), so dt < h^2 / (28 c) = s^2 / (7 c) for h = 2 s; heat steps are
at most 0.1 s^2 / c, taken every few flow steps (:class:`Heat`).
"""

import math

import numpy as np
from numba import njit, prange

from ..effect import Effect, scheduled
from ..kernels import wendland_gf_c
from ..model import lattice_volume
from ..registry import PID, SCRATCH, SOLVER


def laplacian_factor(s, h):
    """kappa = 3 / (v0 sum_j F(r_j) r_j^2) over an infinite cubic lattice of spacing s:
    the factor that makes Brookshaw's sum exact for quadratic fields on the lattice
    (without it, measured: 3.80 for a Laplacian of 4 at h = 2 s, 5% low, which slows
    all diffusion by 5%). The continuous integral of F r^2 is 3 / (the kernel's
    normalisation), so kappa -> 1 as h / s grows."""

    m = int(math.ceil(h / s)) + 1
    r = np.arange(-m, m + 1) * s
    X, Y, Z = np.meshgrid(r, r, r, indexing="ij")
    d = np.sqrt(X**2 + Y**2 + Z**2).ravel()
    d = d[(d > 0) & (d < h)]
    cw = wendland_gf_c.py_func(h)  # in Python (numba's h**5 rounds differently)
    total = np.sum(cw * (1.0 - d / h) ** 3 * d * d)
    return 3.0 / (lattice_volume(s, h) * total)


@njit(cache=True, inline="always")
def _falloff(d0, d1, d2, ih):
    """(1 - r/h), 0 beyond h, of the offset (d0, d1, d2); ih = 1/h."""
    return max(1.0 - math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) * ih, 0.0)


@njit(cache=True, inline="always")
def _exchange(xi, yi, zi, ti, ici, mi, vi, j, px, py, pz, temperature, inv_c, mass, vol, ih):
    """Particle j's heat exchange with i, K_ij (T_j - T_i) / cw: the harmonic mean of the
    two c (0 if either is 0: series conductance) times (m_i V_j + m_j V_i) (1 - r/h)^3."""
    q = _falloff(xi - px[j], yi - py[j], zi - pz[j], ih)
    return 2.0 / (ici + inv_c[j]) * (mi * vol[j] + mass[j] * vi) * q * q * q * (
        temperature[j] - ti)


@njit(cache=True, inline="always")
def _source(xi, yi, zi, ti, ici, mi, j, bpx, bpy, bpz, btemp, bsource, bvol, ih):
    """Wall particle j's exchange with i while its source is on, as a particle at the
    source temperature would (K_ib = 2 c_i m_i V_b F_ib), / cw."""
    q = _falloff(xi - bpx[j], yi - bpy[j], zi - bpz[j], ih)
    return bsource[j] * 2.0 * mi * bvol[j] * q * q * q * (btemp[j] - ti) / ici


@njit(cache=True, parallel=True)
def heat_rates(x, off, end, nbr, boff, bend, bnbr, mass, vol, temperature, inv_c, bx,
               bvol, btemp, bsource, h, kappa, rate):
    """rate[i] = dT_i/dt (K/s) from diffusion among particles and from active wall sources,
    over the step's pair list (sim/neighbours/pair_list.py: the one traversal of the
    incompressible step).

    Parameters
    ----------
    x : (3, N) float64, m, sorted by cell.
    off, end, nbr, boff, bend, bnbr : the pair list's rows (particles, walls).
    mass : (N,) kg; vol : (N,) 1/delta (m^3), from fluid.pressure.
    temperature : (N,) K; inv_c : (N,) 1 / c of the particle's material (s/m^2; 1e300
        for c = 0), so the harmonic mean 2 / (1/c_i + 1/c_j) needs no branch.
    bx, bvol : wall particles (positions, 1/delta).
    kappa : float, :func:`laplacian_factor` of the lattice.
    btemp : (Nb,) K, temperature of each wall particle's source; bsource : (Nb,) float64,
        1 while the wall particle belongs to an active source, else 0.
    rate : (N,) output, K/s.
    """
    cw = wendland_gf_c(h, kappa)   # Wendland C2: F = -(dW/dr)/r = cw (1 - r/h)^3
    ih = 1.0 / h
    px, py, pz = x[0], x[1], x[2]
    bpx, bpy, bpz = bx[0], bx[1], bx[2]
    for i in prange(px.shape[0]):
        ici = inv_c[i]
        if ici > 1e299:
            rate[i] = 0.0
            continue
        xi, yi, zi = px[i], py[i], pz[i]
        ti = temperature[i]
        mi, vi = mass[i], vol[i]
        s = 0.0
        for k in range(off[i], end[i]):
            s += _exchange(xi, yi, zi, ti, ici, mi, vi, nbr[k], px, py, pz, temperature,
                           inv_c, mass, vol, ih)
        for k in range(boff[i], bend[i]):
            s += _source(xi, yi, zi, ti, ici, mi, bnbr[k], bpx, bpy, bpz, btemp, bsource,
                         bvol, ih)
        rate[i] = cw * s / mi


@njit(cache=True, parallel=True)
def euler(temperature, rate, dt):
    """T += rate dt (explicit Euler, the paper's scheme)."""
    for i in prange(temperature.shape[0]):
        temperature[i] += rate[i] * dt


def _inside(x, src):
    """(N,) bool: points x (3, N) inside the heat source's box."""
    return np.all((x >= src.lo[:, None]) & (x <= src.hi[:, None]), axis=0)


class Heat(Effect):
    """Heat diffusion and sources of one run, and the heat pass (allocates at start only).

    As an effect (sim/effect.py): the update stage's heat pass, which integrates the
    temperatures over this effect's diffusion and every effect's ``heating``.

    Sub-cycled: temperature changes slowly next to the flow, so the heat pass runs once
    the steps since its last run add up to its stability interval (dt_heat = 0.1 s^2 /
    c_max, or a heating effect's shorter one), with that accumulated time step. Each
    run is still one explicit Euler step within its bound, and conserves heat exactly; the
    flow's step no longer has to respect the heat bound. Temperatures lag the particles
    by at most dt_heat; :meth:`flush` catches up (before a frame is written).

    Attributes
    ----------
    btemp, bsource : (Nb,) the wall particles' source temperature and active flag (1/0).
    rate : (N,) dT/dt of the last heat pass (K/s).
    interval : float, dt_heat (s).
    ran : bool, whether the last :meth:`step` changed temperatures.
    """

    # per-particle arrays (sim/registry.py): the sort's map, a heat pass's rates
    PARTICLE_ARRAYS = {"where": (PID, SCRATCH), "rate": (SOLVER, SCRATCH)}

    name = "heat"

    def __init__(self, model, walls, state, where):
        n = state.n
        self.model = model
        hs = model.heat
        self.enabled = bool(hs is not None and hs.enabled)
        self.sources = () if hs is None else hs.sources
        nb = walls.x.shape[1]
        self.btemp = np.zeros(nb)
        self.bsource = np.zeros(nb)
        self._wall_in = [_inside(walls.x, src) for src in self.sources]
        # held particles (they never move) inside each source box, by pid
        held = ~state.movable & (state.rigid_id < 0) & ~state.waiting  # rigid ones move
        self._held_in = [state.pid[held & _inside(state.x, src)] for src in self.sources]
        self.where = where  # solver index of each pid (the cell sort's, neighbours/sort.py)
        self.rate = np.zeros(n)
        self.lattice_factor = laplacian_factor(model.spacing, model.h)
        self.interval = np.inf
        if self.enabled:
            if hs.diffusivity_max > 0:
                self.interval = 0.1 * model.spacing ** 2 / hs.diffusivity_max
        self.pending = 0.0
        self.ran = False

    def heats(self):
        return self.enabled

    def heat_interval(self):
        """The diffusion's own bound on a heat sub-step, 0.1 s^2 / c_max (s)."""
        return self.interval

    def update(self, ctx):
        """The heat pass of this step (at its end, t + dt), sub-cycled; ``ctx.heated``
        says whether it ran."""
        self.step(ctx, ctx.dt, ctx.t + ctx.dt, ctx.flush)
        ctx.heated = self.ran
        return None


    def apply_sources(self, state, t):
        """Mark the walls of active sources and set the held particles inside them."""
        self.bsource[:] = 0.0
        for src, inside, held in zip(self.sources, self._wall_in, self._held_in):
            if scheduled(src.intervals, t):
                np.copyto(self.bsource, 1.0, where=inside)
                np.copyto(self.btemp, src.temperature, where=inside)
                if len(held):
                    # only while they are still held: an object hanging until its
                    # release_time, or matter that later joined a rigid body, moves on
                    idx = self.where[held]
                    idx = idx[~state.movable[idx] & (state.rigid_id[idx] < 0)]
                    state.temperature[idx] = src.temperature

    def step(self, ctx, dt, t, force=False):
        """Count dt; when the pending time reaches the heat interval (the least of every
        heating effect's, ``ctx.effects.heat_interval()``) or when ``force``d, advance
        every temperature by it (explicit Euler at the current positions), in as many
        equal sub-steps as keep each within the interval (a flow step longer than the
        interval, as the incompressible solver takes, would otherwise be past the bound:
        a diffusivity of 1 m^2/s at 1 cm spacing reached +-3e251 K in 300 steps). ``t``:
        the time the pass brings the temperatures to (s)."""
        self.ran = False
        if not self.enabled:
            return
        interval = ctx.effects.heat_interval()
        self.pending += dt
        if not force and self.pending + dt <= interval:
            return
        parts = max(1, math.ceil(self.pending / interval * (1.0 - 1e-12)))
        sub = self.pending / parts if parts > 1 else self.pending
        for _ in range(parts):
            self.euler_step(ctx, sub, t)
        self.pending = 0.0
        self.ran = True

    def euler_step(self, ctx, dt, t):
        """One explicit Euler step of dt (within the interval) of every temperature: the
        rates of diffusion and of the active sources over the step's pair list
        (sim/neighbours/pair_list.py, at the current positions), every effect's heating."""
        m, state, walls = self.model, ctx.state, ctx.walls
        self.apply_sources(state, t)
        p = ctx.pair_list()
        heat_rates(state.x, p.off, p.end, p.nbr, p.boff, p.bend, p.bnbr, state.mass,
                   state.vol, state.temperature, state.inv_diffusivity, walls.x,
                   walls.vol, self.btemp, self.bsource, m.h, self.lattice_factor, self.rate)
        ctx.effects.heating(ctx, t, self.rate)
        euler(state.temperature, self.rate, dt)
