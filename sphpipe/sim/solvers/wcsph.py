"""Weakly compressible SPH (Solenthaler 2007 §Fluids, Eq. 9): the pressure is a state
equation of the density, so the step is bound by the speed of sound sqrt(k).

Leap-frog kick-drift-kick for particles and rigid bodies alike: both drift before the
force pass (rigid bodies with their last force and torque) and take the closing half
kick after it. The effects' hooks (sim/effect.py) run at their stages of the step.
tests/test_wcsph_regression.py holds robust per-frame quantities of three scenes to
references within tolerances that round-off stays far under and a change of the
physics exceeds.
"""

import math

import numpy as np

from .. import integrate
from ..fluid import equation_of_state as fluid
from ..neighbours.pair_list import NeighbourList
from ..registry import SCRATCH, SOLVER


class WCSPH:
    """The weakly compressible time step over a :class:`~sphpipe.sim.effect.StepContext`."""

    # per-particle arrays (sim/registry.py): a pair list's number density, by solver index
    PARTICLE_ARRAYS = {"_spare": (SOLVER, SCRATCH)}
    name = "wcsph"

    def __init__(self, ctx):
        self.ctx = ctx
        fx = ctx.effects
        self.rigid, self.bodies = fx.rigid, fx.bodies
        # surface tension walks a pair list (sim/fluid/surface_tension.py); its build also
        # gives the number density, in place of fluid.density's cell walk
        self.tension = fx.surface_tension.enabled
        n = ctx.state.n
        self.list = NeighbourList(n) if self.tension else None
        self._listed = -1   # the cell sort the list was built at
        self._spare = None  # number density of a list built on demand (pair_list)
        self._cell_body = np.empty(ctx.grid.ncell, dtype=np.int32)

    def pair_list(self):
        """The pair list at the current cell sort, for the passes that walk one (surface
        tension, the bonds of freezing particles, ambient cooling's surface weight):
        built on demand when the step has none yet, its number density kept apart from
        the state's."""
        ctx = self.ctx
        if self._listed != ctx.sort.count:
            st, w = ctx.state, ctx.walls
            if self.list is None:
                self.list = NeighbourList(st.n)
            if self._spare is None:
                self._spare = np.zeros(st.n)
            self.list.build(st.x, st.cells, ctx.sorter.cell_start, w, ctx.grid.dims,
                            ctx.model.h, st.waiting, self._spare)
            self._listed = ctx.sort.count
        return self.list

    def compute_forces(self):
        """Density, pressure and forces at the current positions."""
        ctx = self.ctx
        m, st, w = ctx.model, ctx.state, ctx.walls
        mats = m.materials
        cs, dims = ctx.sorter.cell_start, ctx.grid.dims
        # density: fluid and wall particles (Mueller 2005 number density)
        if not self.tension:
            fluid.density(st.x, st.cells, st.mass, cs, w.x, w.cell_start, w.near, dims, m.h,
                          st.rho, st.delta)
        else:  # with the pair list surface tension walks
            self.list.build(st.x, st.cells, cs, w, dims, m.h, st.waiting, st.delta)
            self._listed = ctx.sort.count
            np.multiply(st.mass, st.delta, out=st.rho)
        # which body particles touch anything but their own body (all fluid does)
        if self.bodies.has_solids:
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
        # forces of the effects: surface tension and adhesion (Akinci 2013), elastic
        # bodies (Solenthaler 2007 §Elastic Bodies)
        ctx.effects.forces(ctx, st.a)

    def prime(self):
        """Forces of the initial state, needed by the first half kick."""
        ctx = self.ctx
        ctx.dt = 0.0
        ctx.sort()
        self.compute_forces()
        self.rigid.prime(ctx.state)

    def bounds(self, vmax, amax):
        """This solver's bounds on the step (s): ``sound``, cfl s / (sqrt(k) + |v|max)
        (the largest signal speed, Model.sound_speed), ``force``, 0.25 sqrt(s / |a|max),
        ``viscosity``, 0.125 s^2 / nu_max, and ``dt_max`` (integrate.py's criteria)."""
        m = self.ctx.model
        table = {"sound": m.cfl * m.spacing / (m.sound_speed + vmax), "dt_max": m.dt_max}
        if amax > 0.0:
            table["force"] = 0.25 * math.sqrt(m.spacing / amax)
        if m.nu_max > 0.0:
            table["viscosity"] = 0.125 * m.spacing * m.spacing / m.nu_max
        return table

    def step(self, dt):
        """Advance by ``dt`` seconds with kick-drift-kick Leap-Frog."""
        ctx = self.ctx
        st, fx = ctx.state, ctx.effects
        # effects at the start: objects due are released, emitters' layers leave
        fx.before_step(ctx)
        # integrate (first half): v += a dt/2, x += v dt
        integrate.kick_drift(st.x, st.v, st.a, dt, st.movable)
        # rigid bodies (first half): P, L += (F, tau) dt/2; move bodies and their particles
        self.rigid.drift(st, dt, ctx.t + dt)
        # neighbours: resort by grid cell
        ctx.sort()
        # density -> pressure -> forces (fluid, then the effects')
        self.compute_forces()
        # update: heat (sub-cycled: diffusion, sources, cooling, Eq. 21) -> phase change
        fx.update(ctx)
        # integrate (second half): v += a dt/2
        integrate.kick(st.v, st.a, dt, st.movable)
        # rigid bodies (second half): sum F, tau over each body; P, L += (F, tau) dt/2
        self.rigid.kick(st, dt)
        # effects at the end: fracture (bodies recounted), splashes over an open top
        fx.after_step(ctx)

    def end_frame(self):
        """A frame time is reached: nothing to do (state.p is the equation of state's)."""

    def stats(self):
        """What the progress line and the frame attributes report of the last step."""
        return {}


__all__ = ["WCSPH"]
