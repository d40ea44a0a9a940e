"""The solver: the particle state, the effects that act on it, and the time step.

The effects are peers owned here (walls, elastic bodies and their bonds, rigid bodies,
heat, phase change, surface tension and adhesion, emitters); the time step itself is a strategy behind one seam
(:mod:`sphpipe.sim.solvers`: ``wcsph`` or ``dfsph``, the scene's
``simulation.solver``). What every strategy shares lives here: the cell sort, releases
and emitters, heat and phase change, the blow-up checks and landing on frame times.
"""

import math

import numpy as np

from . import fluid, integrate
from .boundary import Walls, wall_layers
from .bodies import SolidBodies
from .elastic_forces import ElasticForces
from .emitter import Emitters, parking_layers
from .heat import Heat
from .implicit_elastic import ImplicitElasticity
from .model import object_motion
from .neighbours import Grid, SortedGrid, gather, gather_vec
from .phase import PhaseChange
from .rigid import RigidBodies
from .surface_tension import SurfaceTension
from .solvers import time_step


class BlowUp(RuntimeError):
    """The simulation became invalid (NaN, a particle left the container, dt too small)."""


class Solver:
    """Advances a :class:`~sphpipe.sim.model.State` in time under a frozen Model.

    Allocates every buffer once; a step allocates nothing.
    """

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
        self.sorter = SortedGrid(self.grid, state.n)
        # effects, peers of one another
        self.walls = Walls(boundary_x, self.grid, model)
        # the solids: bonds from the initial (pid-ordered) state, their elastic forces,
        # the rigid bodies; recount_bodies sets state.body_id and the rigid bodies
        self.bodies = SolidBodies(model, state)
        self.rigid = RigidBodies(state.n, model.spacing)
        self.elastic = ElasticForces(model, state, self.bodies)
        # with implicit elasticity, the backward-Euler solve of those forces (dfsph's step)
        self.elastic_solve = None
        if model.elasticity == "implicit":
            mats = model.materials
            gamma = (np.zeros(state.n) if mats.zero_energy is None
                     else mats.zero_energy[self.bodies.material])
            self.elastic_solve = ImplicitElasticity(self.elastic, gamma,
                                                    model.elastic_tolerance,
                                                    model.elastic_iterations)
        self.recount_bodies()
        self.emitters = Emitters(model.emitters, state, self.grid, self.bodies.held,
                                 model.gravity)
        self._cell_body = np.empty(len(self.sorter.cell_start) - 1, dtype=np.int32)
        self.heat = Heat(model, self.walls, state)
        self.phase_change = PhaseChange(model, state)
        self.surface_tension = SurfaceTension(model, state.n)
        rel = model.object_release or ()
        self._releases = sorted((t, oid) for oid, t in enumerate(rel) if t > 0)
        self._scratch = {name: np.empty_like(getattr(state, name))
                         for name in state.VEC + state.SCALAR}
        self.time = 0.0
        self.steps = 0
        self.sorts = 0  # cell sorts so far: a pair list built at another count is stale
        self.fixed = 0  # splashes fixed on the ground outside an open tank
        self.broken_bonds = 0
        self.dt = 0.0
        self._primed = False
        # the pressure solver
        self.scheme = time_step(model.solver, self)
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

    # -- pieces every time step shares ------------------------------------------------
    def sort_particles(self):
        """Neighbours: bin particles into grid cells and reorder the carried arrays by cell
        (State.DERIVED ones are recomputed by the force pass, which always follows)."""
        st = self.state
        self.sorter.sort(st.x)
        order = self.sorter.order
        for name in st.VEC + st.SCALAR:
            src = getattr(st, name)
            dst = self._scratch[name]
            (gather_vec if src.ndim == 2 else gather)(src, order, dst)
            setattr(st, name, dst)
            self._scratch[name] = src
        gather(self.sorter.cells, order, st.cells)
        self.sorts += 1

    def find_contacts(self):
        """state.contact: which body particles touch anything but their own body."""
        st = self.state
        if self.bodies.has_solids:
            fluid.contacts(st.cells, st.body_id, st.shield, self.sorter.cell_start,
                           self.grid.dims, self._cell_body, st.contact)

    def release_and_emit(self):
        """Objects whose release time has come are let go; emitters' layers due by now
        leave their outlets."""
        while self._releases and self._releases[0][0] <= self.time + 1e-12:
            self.release(self._releases.pop(0)[1])
        self.emitters.emit(self.state, self.time)

    def prime(self):
        """Forces of the initial state, needed by the first step."""
        self.scheme.prime()
        self._primed = True

    def choose_dt(self):
        """Adaptive dt from the current velocities and accelerations; checks for blow-up."""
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
        dt = self.scheme.choose_dt(math.sqrt(vmax2), math.sqrt(amax2))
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
        self.scheme.step(dt)
        self.time += dt
        self.steps += 1
        self.dt = dt

    def release(self, oid):
        """Let object ``oid`` go: its particles move from now on with the object's velocity
        and angular velocity (about their centre of mass); solid ones join their bodies."""
        st = self.state
        sel = st.object_id == oid
        vel = self.model.object_velocity[oid]
        st.v[:, sel] = object_motion(st.x[:, sel], vel[:3], vel[3:])
        st.movable[sel] = True
        self.bodies.held[st.pid[sel]] = False
        self.recount_bodies()

    def heat_and_phase(self, dt, t, force=False):
        """Heat: diffusion, sources and ambient cooling, run once its pending time fills
        its own stability interval (or when ``force``d); then phase change: phases from
        the new temperatures, bonds of melted and frozen particles, bodies recounted."""
        st = self.state
        # the rates walk the step's pair list (dfsph) or the cells (wcsph, bit for bit)
        self.heat.step(st, self.walls, self.grid, self.sorter.cell_start, dt, t, force,
                       pair_list=self.scheme.pair_list,
                       on_list=self.scheme.HEAT_ON_PAIR_LIST)
        if self.heat.ran:
            self.change_phase()

    def change_phase(self):
        """Phases from the temperatures; where any changed, the bond edits (phase.py),
        then the solids' masks, the elastic geometry around the edits and the bodies."""
        st = self.state
        edited = self.phase_change.step(st, self.bodies.bonds, self.scheme.pair_list)
        if self.phase_change.enabled:
            self.elastic.update_moduli(st)  # E follows each particle's stiffness
        if edited is not None:
            self.bodies.set_masks(st.in_output_order("phase"))
            self.elastic.refresh(edited)
            self.recount_bodies()
        return edited is not None

    def recount_bodies(self):
        """Bodies and rigid bodies from the current bonds (after any bond change)."""
        self.bodies.recount(self.state, self.rigid)

    def fracture(self):
        """Break over-stretched bonds; on any break the elastic geometry and the bodies
        follow. Returns the number of bonds broken."""
        k = self.elastic.break_stretched(self.state)
        if k:
            self.elastic.refresh()
            self.recount_bodies()
        return k

    def advance_to(self, t_end, on_step=None):
        """Step until ``self.time`` reaches ``t_end`` exactly (the last step is shortened)."""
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
            self.heat_and_phase(0.0, self.time, force=True)
