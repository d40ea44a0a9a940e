"""The solver: the particle state, the effects that act on it, and the time step.

The effects are peers owned here, each behind the protocol of :mod:`sphpipe.sim.effect`
(releases, emitters, surface tension and adhesion, heat, the air's cooling, phase change,
the solid bodies, the elastic forces, the rigid bodies, splashes over an open top); the
time step itself is
a strategy behind one seam (:mod:`sphpipe.sim.solvers`: ``wcsph`` or ``dfsph``, the
scene's ``simulation.solver``), handed a :class:`~sphpipe.sim.effect.StepContext`. What
every strategy shares lives here: the cell sort, the step as the least entry of one table
of bounds, the blow-up checks and landing on frame times.
"""

import math

import numpy as np

from . import integrate
from .solids.bodies import SolidBodies
from .fluid.boundary import Splashes, Walls, wall_layers
from .thermal.cooling import AmbientCooling
from .effect import Effects, StepContext
from .solids.elastic_forces import ElasticForces
from .fluid.emitter import Emitters, parking_layers
from .thermal.heat import Heat
from ..grid import Grid
from .neighbours.sort import ParticleSort
from .thermal.phase import PhaseChange
from .release import Releases
from .solids.rigid import RigidBodies
from .fluid.surface_tension import SurfaceTension
from .solvers import time_step
from .registry import ANY, TABLE


class BlowUp(RuntimeError):
    """The simulation became invalid (NaN, a particle left the container, dt too small)."""


class Solver:
    """Advances a :class:`~sphpipe.sim.model.State` in time under a frozen Model.

    Allocates every buffer once; a step allocates nothing.
    """

    # per-particle arrays (sim/registry.py): constants handed to kernels
    PARTICLE_ARRAYS = {"_ones": (ANY, TABLE), "_none": (ANY, TABLE)}

    def __init__(self, model, state, boundary_x):
        self.model = model
        self.state = state
        s, h = model.spacing, model.h
        pad = (wall_layers(s, h) + 1) * s
        lo = model.lo - pad
        hi = model.hi + pad
        if model.open_top:
            hi = hi.copy()
            hi[2] += model.hi[2] - model.lo[2]  # room above an open tank; beyond, cells clamp
        n_wait = 0 if model.emitters is None else model.emitters.n
        if n_wait:  # cell layers below the floor where emitters' particles wait
            lo = lo.copy()
            lo[2] -= parking_layers(n_wait, Grid(lo, hi, h).dims) * h * (1.0 + 1e-9)
        self.grid = Grid(lo, hi, h)
        self.sort = ParticleSort(self.grid, state)
        self.sorter = self.sort.sorter
        self.walls = Walls(boundary_x, self.grid, model)
        # the solids: bonds from the initial (pid-ordered) state, their elastic forces,
        # the rigid bodies (recount sets state.body_id and the rigid bodies)
        # held (fixed, clamped, waiting for release): what does not move now, before the
        # rigid bodies' particles stop moving on their own (State.held)
        state.held[:] = ~state.movable
        self.rigid = RigidBodies(state.n, model.spacing)
        self.bodies = SolidBodies(model, state, self.rigid, self.sort.where)
        self.elastic = ElasticForces(model, state, self.bodies)
        self.bodies.recount(state)
        self.emitters = Emitters(model.emitters, state, self.grid, model.gravity,
                                 self.sort.where)
        self.heat = Heat(model, self.walls, state, self.sort.where)
        self.cooling = AmbientCooling(model, state.n)
        self.phase_change = PhaseChange(model, state, self.bodies.bonds)
        self.surface_tension = SurfaceTension(model, state.n)
        self.releases = Releases(model)
        self.splashes = Splashes(model)
        # the effects in the order their hooks run (sim/effect.py): releases before the
        # emitters; heat, then phase change from its temperatures, then the solids follow
        # the bond edits (masks and bodies, then the elastic geometry); fracture before
        # the splashes at the end of a step
        self.effects = Effects([self.releases, self.emitters, self.surface_tension,
                                self.heat, self.cooling, self.phase_change, self.bodies,
                                self.elastic, self.rigid, self.splashes])
        self.ctx = StepContext(model, state, self.walls, self.grid, self.sort,
                               self.effects)
        self.time = 0.0
        self.steps = 0
        self.dt = 0.0
        self.bound = ""  # what bounded the last step (an entry of the bounds table)
        self._primed = False
        # the pressure solver
        self.scheme = time_step(model.solver, self.ctx)
        self.ctx.pair_list = self.scheme.pair_list
        # the field checks (check_fields): temperatures within the range of every
        # temperature the scene sets, +-1% of it (explicit diffusion within its bound is a
        # convex average of neighbours: it cannot leave that range)
        temps = [float(state.temperature.min()), float(state.temperature.max())]
        if model.heat is not None:
            temps += [src.temperature for src in model.heat.sources]
            if model.heat.surface_cooling > 0:
                temps.append(model.heat.ambient_temperature)
        pad = 0.01 * (max(temps) - min(temps)) + 1e-6 * max(temps)
        self.temperature_range = (min(temps) - pad, max(temps) + pad)
        self._ones = np.ones(state.n)
        self._none = np.zeros(state.n, dtype=np.bool_)

    @property
    def elastic_solve(self):
        """The implicit elastic solve of the step (dfsph with implicit elasticity), or None."""
        return getattr(self.scheme, "elastic_solve", None)

    @property
    def fixed(self):
        """Splashes fixed on the ground outside an open tank so far."""
        return self.splashes.fixed

    @property
    def broken_bonds(self):
        """Bonds broken by fracture so far."""
        return self.elastic.broken_total

    # -- pieces every time step shares ------------------------------------------------
    def prime(self):
        """Forces of the initial state, needed by the first step."""
        self.scheme.prime()
        self._primed = True

    def choose_dt(self):
        """The step: the least entry of the bounds table (the strategy's own bounds and
        every effect's, sim/effect.py), which ``self.bound`` names; checks for blow-up."""
        m, st = self.model, self.state
        vmax2, amax2, bad, idx = integrate.motion_extremes(
            st.x, st.v, st.a, m.lo, m.hi, m.h, m.open_top, st.escaped, st.waiting)
        if bad:
            raise BlowUp(f"non-finite position, velocity or acceleration (particle {st.pid[idx]})")
        if idx >= 0:
            raise BlowUp(f"particle {st.pid[idx]} left the container at "
                         f"{np.round(st.x[:, idx], 4).tolist()}")
        self.check_fields()
        # particles about to leave an emitter enter at the jet speed
        vmax2 = max(vmax2, self.emitters.speed(self.time, m.dt_max) ** 2)
        self.ctx.t = self.time
        table = self.scheme.bounds(math.sqrt(vmax2), math.sqrt(amax2))
        table.update(self.effects.bounds(self.ctx))
        self.bound = min(table, key=table.get)
        dt = table[self.bound]
        if dt < m.dt_min:
            raise BlowUp(f"time step {dt:.6g} s fell below dt_min = {m.dt_min:.6g} s "
                         f"(max |v| = {math.sqrt(vmax2):.3g} m/s, max |a| = {math.sqrt(amax2):.3g} m/s^2)")
        return dt

    # a density this many times the rest density, or an equivalent strain this large,
    # is no state an SPH scene comes back from (a blow-up that has not yet reached the
    # positions); temperatures are bounded by temperature_range
    DENSITY_LIMIT = 5.0
    STRAIN_LIMIT = 10.0

    def check_fields(self):
        """BlowUp naming the quantity and the particle when a temperature, density or
        strain is not finite or is out of its bound (the run names frame and step)."""
        st = self.state
        lo, hi = self.temperature_range
        i = integrate.first_outside(st.temperature, self._ones, lo, hi, self._none)
        if i >= 0:
            raise BlowUp(f"temperature of particle {st.pid[i]} is {st.temperature[i]:.4g} K, "
                         f"outside {lo:.5g}..{hi:.5g} K (the scene's temperatures, +-1%)")
        if self._primed:
            i = integrate.first_outside(st.rho, st.rest_rho, 0.0, self.DENSITY_LIMIT,
                                        st.waiting)
            if i >= 0:
                raise BlowUp(f"density of particle {st.pid[i]} is {st.rho[i]:.4g} kg/m^3, "
                             f"not within 0..{self.DENSITY_LIMIT:g}x its rest density "
                             f"{st.rest_rho[i]:.4g}")
        el = self.elastic
        if el.n:
            i = integrate.first_outside(el.strain, self._ones, 0.0, self.STRAIN_LIMIT,
                                        self._none)
            if i >= 0:
                raise BlowUp(f"strain of particle {i} is {el.strain[i]:.4g}, not within "
                             f"0..{self.STRAIN_LIMIT:g} (von Mises equivalent)")

    def step(self, dt):
        """Advance by ``dt`` seconds with the scene's pressure solver."""
        if not self._primed:
            self.prime()
        self.ctx.t, self.ctx.dt = self.time, dt
        self.scheme.step(dt)
        self.time += dt
        self.steps += 1
        self.dt = dt

    def heat_and_phase(self, force=False):
        """The update stage (sim/effect.py): the heat pass (sub-cycled: it runs once its
        pending time fills its own stability interval, or when ``force``d), then phase
        change from the new temperatures and the solids following its bond edits."""
        self.ctx.flush = force
        self.effects.update(self.ctx)
        self.ctx.flush = False

    def change_phase(self):
        """Phases from the current temperatures (the update stage after a heat pass,
        without one), the solids following the bond edits; whether any phase changed."""
        self.ctx.heated = True
        return self.effects.update(self.ctx, skip=("heat",))

    def recount_bodies(self):
        """Bodies and rigid bodies from the current bonds (after a bond change by hand)."""
        self.bodies.recount(self.state)

    def advance_to(self, t_end, on_step=None):
        """Step until ``self.time`` reaches ``t_end`` exactly (the last step is shortened).
        ``t_end`` is a frame time: under DFSPH state.p is then the mean pressure over the
        steps since the previous call (solvers/dfsph.py)."""
        if not self._primed:
            self.prime()
        while self.time < t_end - 1e-12:
            dt = self.choose_dt()
            remaining = t_end - self.time
            if remaining < 1.5 * dt:  # land on the frame time without a sliver step
                dt = remaining if remaining <= dt else 0.5 * remaining
            self.step(dt)
            if on_step is not None:
                on_step(self)
        # temperatures and phases catch up with the frame time
        if self.heat.pending > 0.0:
            self.ctx.t, self.ctx.dt = self.time, 0.0
            self.heat_and_phase(force=True)
        # the strategy's means over the frame (DFSPH's pressure) are complete
        self.scheme.end_frame()
