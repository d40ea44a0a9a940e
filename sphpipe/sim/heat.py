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
source box are set to its temperature. Ambient cooling relaxes the free surface towards
the ambient temperature, weighted by how much of a free surface a particle is: the
length of its surface normal n_i = h sum_j V_j grad W_ij (over particles and walls, the
normal of Akinci et al. 2013) against a flat lattice surface's (:func:`surface_weight`).
Not the number-density deficit, which it was until measured failing: under WCSPH the
pressure is clamped at zero, so a resting free surface packs until its number density
is the rest density, and its deficit (the old weight) is 0 (the top of a liquid pool
measured delta / delta0 = 0.97-1.00: it never cooled).

Stability (explicit Euler): by Gershgorin the largest decay rate is at most
2 max_i sum_j K_ij / m_i ~ 56 c / h^2 on a lattice (the integral of F over the support is
14 / h^2 for Wendland C2), so dt < h^2 / (28 c) = s^2 / (7 c) for h = 2 s; heat steps are
at most 0.1 s^2 / c, taken every few flow steps (:class:`Heat`).
"""

import math

import numpy as np
from numba import njit, prange

from .kernels import wendland_gf, wendland_gf_c
from .model import lattice_volume
from .neighbours import cell_coords, row_range


def laplacian_factor(s, h):
    """kappa = 3 / (v0 sum_j F(r_j) r_j^2) over an infinite cubic lattice of spacing s:
    the factor that makes Brookshaw's sum exact for quadratic fields on the lattice
    (without it, measured: 3.80 for a Laplacian of 4 at h = 2 s, 5% low, which slows
    all diffusion by 5%). The continuous integral of F r^2 is 3 / (the kernel's
    normalisation), so kappa -> 1 as h / s grows."""
    from .model import lattice_volume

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
    over the step's pair list (sim/neighbour_list.py: the one traversal of the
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
def heat_rates_cells(x, cells, mass, vol, temperature, inv_c, cell_start, bx, bcell_start,
                     bvol, btemp, bsource, wall_near, dims, h, kappa, rate):
    """:func:`heat_rates` walking the cells instead of a pair list: the weakly compressible
    step's own traversal, kept as it was before the pair list so that its frames stay bit
    for bit (tests/test_wcsph_regression.py: the list keeps particle and wall neighbours
    apart, the cell walk interleaves them row by row, and the sum's order is its
    rounding). The pair terms are the same functions. ``cells``, ``cell_start``,
    ``bcell_start``, ``wall_near``, ``dims``: the cell sort (sim/neighbours.py)."""
    cw = wendland_gf_c(h, kappa)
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
        c = cells[i]
        near = wall_near[c]
        cx, cy, cz = cell_coords(c, dims)
        for dz in range(-1, 2):
            for dy in range(-1, 2):
                a, b = row_range(cell_start, cx, cy, cz, dims, dy, dz)
                for j in range(np.uint64(a), np.uint64(b)):
                    s += _exchange(xi, yi, zi, ti, ici, mi, vi, j, px, py, pz, temperature,
                                   inv_c, mass, vol, ih)
                if not near:
                    continue
                a, b = row_range(bcell_start, cx, cy, cz, dims, dy, dz)
                for j in range(np.uint64(a), np.uint64(b)):
                    s += _source(xi, yi, zi, ti, ici, mi, j, bpx, bpy, bpz, btemp, bsource,
                                 bvol, ih)
        rate[i] = cw * s / mi


def flat_surface_normal(s, h):
    """|n| = |h sum_j v0 grad W_ij| of a particle on the flat top face of a cubic lattice of
    spacing s (the neighbours below and beside it): the normal's length that counts as a
    whole free surface (:func:`surface_weight`)."""
    m = int(math.ceil(h / s)) + 1
    r = np.arange(-m, m + 1) * s
    X, Y, Z = np.meshgrid(r, r, -np.arange(0, m + 1) * s, indexing="ij")
    d = np.stack([X.ravel(), Y.ravel(), Z.ravel()])
    q = np.sqrt((d ** 2).sum(axis=0))
    keep = (q > 0) & (q < h)
    g = np.array([wendland_gf(float(v), h) for v in q[keep]])
    # grad_i W_ij = -gf(r) (x_i - x_j), x_i - x_j = -d
    return abs(h * lattice_volume(s, h) * float(np.sum(g * d[2, keep])))


# the normal's length (share of a flat surface's) below which a particle is inside (the
# normals of a disordered liquid's inside scatter up to about this) and above which it
# is all surface
SURFACE_FROM, SURFACE_FULL = 0.25, 0.75


@njit(cache=True, parallel=True)
def surface_weight(off, end, nbr, grad, boff, bend, bnbr, bgrad, vol, bvol, h, flat, out):
    """out[i] in [0, 1]: how much of a free surface particle i is, from its surface normal
    n_i = h sum_j V_j grad_i W_ij over the step's pair list (particles and walls: a
    particle against a wall is not in the air): 0 where |n_i| / flat <= SURFACE_FROM, 1
    from SURFACE_FULL on, linear between (``flat``: :func:`flat_surface_normal`). A
    particle without neighbours (an emitter's waiting one: its row is empty) gets 0."""
    span = SURFACE_FULL - SURFACE_FROM
    for i in prange(off.shape[0]):
        n0 = 0.0
        n1 = 0.0
        n2 = 0.0
        for k in range(off[i], end[i]):
            v = vol[nbr[k]]
            n0 += v * grad[0, k]
            n1 += v * grad[1, k]
            n2 += v * grad[2, k]
        for k in range(boff[i], bend[i]):
            v = bvol[bnbr[k]]
            n0 += v * bgrad[0, k]
            n1 += v * bgrad[1, k]
            n2 += v * bgrad[2, k]
        q = h * math.sqrt(n0 * n0 + n1 * n1 + n2 * n2) / flat
        w = min(max((q - SURFACE_FROM) / span, 0.0), 1.0)
        out[i] = w if end[i] > off[i] else 0.0


@njit(cache=True, parallel=True)
def ambient_cooling(weight, temperature, rate_coefficient, ambient, rate):
    """rate += -lambda w_i (T_i - T_amb) with the surface weight w_i (:func:`surface_weight`):
    0 inside, 1 at a free surface. rate_coefficient : lambda (1/s)."""
    for i in prange(weight.shape[0]):
        rate[i] -= rate_coefficient * weight[i] * (temperature[i] - ambient)


@njit(cache=True, parallel=True)
def euler(temperature, rate, dt):
    """T += rate dt (explicit Euler, the paper's scheme)."""
    for i in prange(temperature.shape[0]):
        temperature[i] += rate[i] * dt


def _inside(x, src):
    """(N,) bool: points x (3, N) inside the heat source's box."""
    return np.all((x >= src.lo[:, None]) & (x <= src.hi[:, None]), axis=0)


class Heat:
    """Heat diffusion, sources and ambient cooling of one run (allocates at start only).

    Sub-cycled: temperature changes slowly next to the flow, so the heat pass runs once
    the steps since its last run add up to its own stability interval (dt_heat = 0.1 s^2
    / c_max, and 0.5 / lambda for ambient cooling), with that accumulated time step. Each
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

    def __init__(self, model, walls, state):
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
        self._where = np.empty(n, dtype=np.int64)
        self.rate = np.zeros(n)
        self.weight = np.zeros(n)  # surface weight of ambient cooling
        self.kappa = laplacian_factor(model.spacing, model.h)
        self.flat = flat_surface_normal(model.spacing, model.h)
        self.interval = np.inf
        if self.enabled:
            if hs.diffusivity_max > 0:
                self.interval = 0.1 * model.spacing ** 2 / hs.diffusivity_max
            if hs.surface_cooling > 0:
                self.interval = min(self.interval, 0.5 / hs.surface_cooling)
        self.pending = 0.0
        self.ran = False

    @staticmethod
    def on(intervals, t):
        """Whether a schedule ((start, end), ...) is on at time t (None: always)."""
        if intervals is None:
            return True
        return any(a <= t < b for a, b in intervals)

    def apply_sources(self, state, t):
        """Mark the walls of active sources and set the held particles inside them."""
        self.bsource[:] = 0.0
        if any(len(h) for h in self._held_in):
            self._where[state.pid] = np.arange(state.n)
        for src, inside, held in zip(self.sources, self._wall_in, self._held_in):
            if self.on(src.intervals, t):
                np.copyto(self.bsource, 1.0, where=inside)
                np.copyto(self.btemp, src.temperature, where=inside)
                if len(held):
                    # only while they are still held: an object hanging until its
                    # release_time, or matter that later joined a rigid body, moves on
                    idx = self._where[held]
                    idx = idx[~state.movable[idx] & (state.rigid_id[idx] < 0)]
                    state.temperature[idx] = src.temperature

    def step(self, state, walls, grid, cell_start, dt, t, force=False, *, pair_list,
             on_list):
        """Count dt; when the pending time reaches the heat interval (or ``force``), advance
        every temperature by it (explicit Euler at the current positions), in as many
        equal sub-steps as keep each within the interval (a flow step longer than the
        interval, as the incompressible solver takes, would otherwise be past the bound:
        a diffusivity of 1 m^2/s at 1 cm spacing reached +-3e251 K in 300 steps).
        ``pair_list()`` gives the step's pair list (sim/neighbour_list.py) at these
        positions; the rates walk it when ``on_list``, else the cells (the weakly
        compressible step's way, bit for bit as before); ambient cooling's surface
        weight always reads it."""
        self.ran = False
        if not self.enabled:
            return
        self.pending += dt
        if not force and self.pending + dt <= self.interval:
            return
        parts = max(1, math.ceil(self.pending / self.interval * (1.0 - 1e-12)))
        sub = self.pending / parts if parts > 1 else self.pending
        for _ in range(parts):
            self._euler(state, walls, grid, cell_start, sub, t, pair_list, on_list)
        self.pending = 0.0
        self.ran = True

    def _euler(self, state, walls, grid, cell_start, dt, t, pair_list, on_list):
        """One explicit Euler step of dt (within the interval) of every temperature."""
        m = self.model
        hs = m.heat
        self.apply_sources(state, t)
        if not on_list:
            heat_rates_cells(state.x, state.cells, state.mass, state.vol, state.temperature,
                             state.inv_diffusivity, cell_start, walls.x, walls.cell_start,
                             walls.vol, self.btemp, self.bsource, walls.near, grid.dims, m.h,
                             self.kappa, self.rate)
        else:
            p = pair_list()
            heat_rates(state.x, p.off, p.end, p.nbr, p.boff, p.bend, p.bnbr, state.mass,
                       state.vol, state.temperature, state.inv_diffusivity, walls.x,
                       walls.vol, self.btemp, self.bsource, m.h, self.kappa, self.rate)
        if hs.surface_cooling > 0.0 and self.on(hs.cooling_intervals, t):
            # the air cools the free surface; particles waiting in an emitter have no
            # neighbours in the list and keep their temperature: they are not in the air
            p = pair_list()
            surface_weight(p.off, p.end, p.nbr, p.grad, p.boff, p.bend, p.bnbr, p.bgrad,
                           state.vol, walls.vol, m.h, self.flat, self.weight)
            ambient_cooling(self.weight, state.temperature, hs.surface_cooling,
                            hs.ambient_temperature, self.rate)
        euler(state.temperature, self.rate, dt)
