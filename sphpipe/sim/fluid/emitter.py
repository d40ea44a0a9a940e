"""Nozzle emitters: liquid poured into the scene over time (Solenthaler 2007, Figs. 12-13:
"hot liquid matter is dropped into a cold viscous liquid").

An emitter's outlet is a disc across the jet. Its layers of particles, on the square
lattice of spacing s in the disc, leave at t_k = start + k s / |v| (k = 0, 1, ... while
t_k <= stop), so consecutive layers are one spacing apart along the jet and the jet is a
lattice at rest density: it carries the volume flux n_layer s^2 |v| (m^3/s).

All emitted particles exist from the start (the frame file keeps one particle set, and
a step allocates nothing). Until its layer is due a particle *waits*: it is not movable
and it is parked on a lattice of isolated sites, one per grid cell, in extra cell layers
below the floor, farther than h from each other, from the walls and from everything
else, so no pair pass sees it and it sees nothing. Its temperature stays the emitter's
(the heat pass skips waiting particles). The parking cells are the lowest cells of the
grid, so after each sort the waiting particles are the first slots of the state.
At its time a layer is placed on the outlet, moved on along its free fall for the part
of a step since t_k, and set free with the jet velocity.
"""

import dataclasses
import math

import numpy as np

from ...phases import Phase
from ..effect import Effect
from ..registry import PID, SCRATCH


@dataclasses.dataclass(frozen=True)
class EmitterModel:
    """The emitted particles of a run, in their output (pid) order, which is the order
    they leave in: pids ``first .. first + n - 1``.

    Attributes
    ----------
    first : int, pid of the first emitted particle (emitters follow the objects).
    site : (3, n) float64, m, each particle's place in its outlet disc.
    velocity : (3, n) float64, m/s, its jet velocity.
    time : (n,) float64, s, when its layer leaves (non-decreasing).
    emitter : (n,) int32, index of its emitter in the scene's ``[[emitters]]``.
    """

    first: int
    site: np.ndarray
    velocity: np.ndarray
    time: np.ndarray
    emitter: np.ndarray

    @property
    def n(self):
        return self.time.shape[0]


def outlet_sites(center, radius, velocity, spacing):
    """(3, K) lattice sites of one layer of the outlet disc (m): a square lattice of
    ``spacing`` across the jet direction, centred on ``center``, within ``radius`` (the
    centre alone when the disc is smaller than half a spacing)."""
    u = np.asarray(velocity, dtype=np.float64)
    u = u / np.linalg.norm(u)
    # a unit vector across the jet: the axis least aligned with it, made orthogonal
    e1 = np.eye(3)[int(np.argmin(np.abs(u)))]
    e1 = e1 - u * (e1 @ u)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    m = int(math.floor(radius / spacing + 1e-9))
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1), indexing="ij")
    inside = (i * i + j * j) * spacing**2 <= radius**2 * (1 + 1e-9)
    ij = np.stack([i[inside], j[inside]], axis=1).astype(np.float64)  # i-major, as before
    return (np.asarray(center, dtype=np.float64)[:, None]
            + spacing * (e1[:, None] * ij[:, 0] + e2[:, None] * ij[:, 1]))


def layer_times(start, stop, speed, spacing):
    """Times (s) at which an emitter's layers leave: start + k spacing / speed <= stop."""
    period = spacing / speed
    count = int(math.floor((stop - start) / period + 1e-9)) + 1
    return start + period * np.arange(count)


def emitter_particles(emitters, spacing, first):
    """EmitterModel of the scene's ``emitters`` at particle ``spacing`` (m), the first
    emitted particle having pid ``first``; None without emitters."""
    if not emitters:
        return None
    site, vel, times, which = [], [], [], []
    for e, em in enumerate(emitters):
        sites = outlet_sites(em.center, em.radius, em.velocity, spacing)
        speed = float(np.linalg.norm(em.velocity))
        for t in layer_times(em.start, em.stop, speed, spacing):
            site.append(sites)
            vel.append(np.repeat(np.asarray(em.velocity, dtype=np.float64)[:, None],
                                 sites.shape[1], axis=1))
            times.append(np.full(sites.shape[1], t))
            which.append(np.full(sites.shape[1], e, dtype=np.int32))
    time = np.concatenate(times)
    order = np.argsort(time, kind="stable")  # leave in pid order
    return EmitterModel(first=first, site=np.concatenate(site, axis=1)[:, order],
                        velocity=np.concatenate(vel, axis=1)[:, order], time=time[order],
                        emitter=np.concatenate(which)[order])


def parking_layers(n, dims):
    """Cell layers needed below the grid to park ``n`` particles one per cell, plus one
    empty layer that keeps them farther than h from the walls; 0 when ``n`` is 0."""
    per_layer = int(dims[0] * dims[1])
    return 0 if n == 0 else -(-n // per_layer) + 1


class Emitters(Effect):
    """Run-time side of the emitters: parks the waiting particles and lets them go
    (as an effect, sim/effect.py: at the start of every step, the layers due leave).

    ``waiting`` (the state's array) says which particles still wait; ``count`` is how
    many do, and after every sort they are the slots ``0 .. count - 1``.
    """

    # per-particle arrays (sim/registry.py): the sort's pid -> solver index map
    PARTICLE_ARRAYS = {"where": (PID, SCRATCH)}

    name = "emitters"

    def before_step(self, ctx):
        """Layers due by the start of this step leave their outlets."""
        self.emit(ctx.state, ctx.t)

    def __init__(self, em_model, state, grid, gravity, where):
        self.model = em_model
        self._g = np.asarray(gravity, dtype=np.float64)
        self.next = 0  # emitted so far (in leaving order)
        self.where = where  # solver index of each pid (the cell sort's, neighbours/sort.py)
        if em_model is None:
            return
        pids = em_model.first + np.arange(em_model.n)
        slots = np.empty(state.n, dtype=np.int64)
        slots[state.pid] = np.arange(state.n)  # before the first sort
        per_layer = int(grid.dims[0] * grid.dims[1])
        k = np.arange(em_model.n)
        cx, cy, cz = k % grid.dims[0], (k // grid.dims[0]) % grid.dims[1], k // per_layer
        park = grid.origin[:, None] + grid.cell * (np.stack([cx, cy, cz]) + 0.5)
        s = slots[pids]
        state.x[:, s] = park
        state.v[:, s] = 0.0
        state.movable[s] = False
        state.waiting[s] = True

    @property
    def count(self):
        """Particles still waiting."""
        return 0 if self.model is None else self.model.n - self.next

    def due(self, t):
        """Number of particles whose layer leaves by time ``t`` (s)."""
        if self.model is None:
            return 0
        return int(np.searchsorted(self.model.time, t + 1e-12, side="right"))

    def speed(self, t, horizon):
        """Largest jet speed (m/s) of the particles that leave by ``t + horizon`` (s), 0
        if none: they enter at it, so the time step must allow for it beforehand (and
        only then: a scene runs as without its emitters until they start)."""
        if self.model is None:
            return 0.0
        k = self.due(t + horizon)
        if k <= self.next:
            return 0.0
        v = self.model.velocity[:, self.next:k]
        return float(np.sqrt((v * v).sum(axis=0)).max())

    def emit(self, state, t):
        """Let go every particle whose layer has left by ``t`` (s): it is placed at its
        outlet site moved on by v (t - t_k) and moves from now on with the jet velocity."""
        k = self.due(t)
        if k <= self.next:
            return 0
        em = self.model
        sel = slice(self.next, k)
        pids = em.first + np.arange(self.next, k)
        s = self.where[pids]
        # the part of a step the layer has flown since it left: a free fall (its
        # acceleration, from the last force pass where it was alone, is gravity)
        tau = t - em.time[sel]
        state.x[:, s] = em.site[:, sel] + em.velocity[:, sel] * tau + 0.5 * self._g[:, None] * tau**2
        state.v[:, s] = em.velocity[:, sel] + self._g[:, None] * tau
        state.movable[s] = True
        state.waiting[s] = False
        state.held[s] = False
        n = k - self.next
        self.next = k
        return n

    def patch_output(self, data):
        """Frame data of the waiting particles: phase 4 and their place in the outlet."""
        if self.model is None or self.count == 0:
            return data
        em = self.model
        pids = em.first + np.arange(self.next, em.n)
        data["position"][pids] = em.site[:, self.next:].T
        data["velocity"][pids] = 0.0
        data["phase"][pids] = Phase.WAITING
        return data

