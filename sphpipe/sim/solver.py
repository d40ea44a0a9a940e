"""The time step: a short ordered list of named calls over the particle state.

neighbours -> density -> pressure -> forces (fluid, elastic) -> heat
-> phase change -> integrate -> fracture -> rigid bodies -> boundaries.

Leap-frog kick-drift-kick for particles and rigid bodies alike: both drift before the
force pass (rigid bodies with their last force and torque) and take the closing half
kick after it.
"""

import math

import numpy as np

from . import boundary, fluid, integrate
from .heat import Heat
from .model import object_motion
from .phase import PhaseChange
from .elastic_bodies import ElasticBodies
from .boundary import wall_layers
from .emitter import Emitters, parking_layers
from .neighbours import Grid, SortedGrid, gather, gather_vec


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
        self.walls = boundary.Walls(boundary_x, self.grid, model)
        # bonds from the initial (pid-ordered) state; sets state.body_id
        self.elastic = ElasticBodies(model, state)
        self.emitters = Emitters(model.emitters, state, self.grid, self.elastic.held,
                                model.gravity)
        self._cell_body = np.empty(len(self.sorter.cell_start) - 1, dtype=np.int32)
        self.heat = Heat(model, self.walls, state)
        self.phase_change = PhaseChange(model, state)
        rel = model.object_release or ()
        self._releases = sorted((t, oid) for oid, t in enumerate(rel) if t > 0)
        self._scratch = {name: np.empty_like(getattr(state, name))
                         for name in state.VEC + state.SCALAR}
        self.time = 0.0
        self.steps = 0
        self.fixed = 0  # splashes fixed on the ground outside an open tank
        self.broken_bonds = 0
        self.dt = 0.0
        self._primed = False

    # -- pieces of the step ---------------------------------------------------------
    def sort_particles(self):
        """Neighbours: bin particles into grid cells and reorder the carried arrays by cell
        (State.DERIVED ones are recomputed by compute_forces, which always follows)."""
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

    def compute_forces(self, dt=0.0):
        """Density, pressure and forces at the current positions (``dt``: the step being
        taken, for plastic creep)."""
        m, st = self.model, self.state
        mats = m.materials
        cs, dims = self.sorter.cell_start, self.grid.dims
        w = self.walls
        # density: fluid and wall particles (Mueller 2005 number density)
        fluid.density(st.x, st.cells, st.mass, cs, w.x, w.cell_start, w.near, dims, m.h,
                      st.rho, st.delta)
        # which body particles touch anything but their own body (all fluid does)
        if self.elastic.has_solids:
            fluid.contacts(st.cells, st.body_id, st.shield, cs, dims, self._cell_body,
                           st.contact)
        # pressure: equation of state (Solenthaler 2007, Eq. 9), fluid and walls
        fluid.pressure(st.rho, st.delta, st.material, st.rest_rho, mats.gas_constant,
                       st.p, st.pd, st.vol)
        w.update(st.x, cs, dims, m)
        # forces: pressure, viscosity, gravity (Eqs. 7-8)
        fluid.forces(st.x, st.v, st.cells, st.mass, st.vol, st.pd, st.mu, st.body_id,
                     st.shield, st.contact, cs, w.x,
                     w.cell_start, w.vol, w.pd, w.near, dims, m.h, m.v0, m.wall_friction,
                     m.gravity, st.a)
        # forces: elastic bodies (Solenthaler 2007 §Elastic Bodies)
        self.elastic.forces(st, dt)

    def prime(self):
        """Forces of the initial state, needed by the first half kick."""
        self.sort_particles()
        self.compute_forces()
        self.elastic.rigid.prime(self.state)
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
        # particles about to leave an emitter enter at the jet speed
        vmax2 = max(vmax2, self.emitters.speed(self.time, m.dt_max) ** 2)
        dt = integrate.stable_dt(math.sqrt(vmax2), math.sqrt(amax2), m.sound_speed, m.nu_max,
                                 m.spacing, m.cfl, m.dt_min, m.dt_max)
        if dt < m.dt_min:
            raise BlowUp(f"time step {dt:.6g} s fell below dt_min = {m.dt_min:.6g} s "
                         f"(max |v| = {math.sqrt(vmax2):.3g} m/s, max |a| = {math.sqrt(amax2):.3g} m/s^2)")
        return dt

    def step(self, dt):
        """Advance by ``dt`` seconds with kick-drift-kick Leap-Frog."""
        m, st = self.model, self.state
        if not self._primed:
            self.prime()
        # objects whose release time has come are let go (emitted)
        while self._releases and self._releases[0][0] <= self.time + 1e-12:
            self.release(self._releases.pop(0)[1])
        # emitters: layers due by now leave their outlets
        self.emitters.emit(st, self.time)
        # integrate (first half): v += a dt/2, x += v dt
        integrate.kick_drift(st.x, st.v, st.a, dt, st.movable)
        # rigid bodies (first half): P, L += (F, tau) dt/2; move bodies and their particles
        self.elastic.rigid.drift(st, dt, self.time + dt)
        # neighbours: resort by grid cell
        self.sort_particles()
        # density -> pressure -> forces (fluid, elastic)
        self.compute_forces(dt)
        # heat (sub-cycled: diffusion, sources, cooling, Eq. 21) -> phase change
        self.heat_and_phase(dt, self.time + dt)
        # integrate (second half): v += a dt/2
        integrate.kick(st.v, st.a, dt, st.movable)
        # rigid bodies (second half): sum F, tau over each body; P, L += (F, tau) dt/2
        self.elastic.rigid.kick(st, dt)
        # fracture: over-stretched bonds break, bodies are recounted
        self.broken_bonds += self.elastic.fracture(st)
        # boundaries: splashes over the walls of an open tank settle outside it
        self.fixed += boundary.retire_escaped(st.x, st.v, st.a, st.movable, st.phase,
                                              st.escaped, m.lo, m.hi, m.h, m.spacing,
                                              m.open_top)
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
        self.elastic.held[st.pid[sel]] = False
        self.elastic.recount(st)

    def heat_and_phase(self, dt, t, force=False):
        """Heat: diffusion, sources and ambient cooling, run once its pending time fills
        its own stability interval (or when ``force``d); then phase change: phases from
        the new temperatures, bonds of melted and frozen particles, bodies recounted."""
        st = self.state
        self.heat.step(st, self.walls, self.grid, self.sorter.cell_start, dt, t, force)
        if self.heat.ran:
            self.phase_change.step(st, self.elastic, self.grid, self.sorter.cell_start)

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
