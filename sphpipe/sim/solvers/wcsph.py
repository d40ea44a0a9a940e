"""Weakly compressible SPH (Solenthaler 2007 §Fluids, Eq. 9): the pressure is a state
equation of the density, so the step is bound by the speed of sound sqrt(k).

Leap-frog kick-drift-kick for particles and rigid bodies alike: both drift before the
force pass (rigid bodies with their last force and torque) and take the closing half
kick after it. The solver's frames were those of sphpipe before the pressure-solver seam,
bit for bit, on the CPU model that made that comparison's references; on any CPU,
tests/test_wcsph_regression.py holds robust per-frame quantities of three scenes to
references within tolerances that round-off stays far under and a change of the
physics exceeds.
"""

import numpy as np

from .. import boundary, fluid, integrate
from ..neighbour_list import NeighbourList


class WCSPH:
    """The weakly compressible time step over a :class:`~sphpipe.sim.solver.Solver`'s
    state and effects."""

    name = "wcsph"
    # density, forces and heat walk the cells as they did before the pair list, so that
    # the frames stay bit for bit (a list keeps wall and particle neighbours apart, the
    # cell walk interleaves them, and a sum's order is its rounding)
    HEAT_ON_PAIR_LIST = False

    def __init__(self, solver):
        self.solver = solver
        # surface tension walks a pair list (sim/surface_tension.py); its build also
        # gives the number density, in place of fluid.density's cell walk
        self.tension = solver.surface_tension.enabled
        self.list = NeighbourList(solver.state.n) if self.tension else None
        self._listed = -1   # the cell sort the list was built at
        self._spare = None  # number density of a list built on demand (pair_list)

    def pair_list(self):
        """The pair list at the current cell sort, for the passes that walk one (surface
        tension, the bonds of freezing particles, ambient cooling's surface weight):
        built on demand when the step has none yet, its number density kept apart from
        the state's."""
        sv = self.solver
        if self._listed != sv.sorts:
            st, w = sv.state, sv.walls
            if self.list is None:
                self.list = NeighbourList(st.n)
            if self._spare is None:
                self._spare = np.zeros(st.n)
            self.list.build(st.x, st.cells, sv.sorter.cell_start, w, sv.grid.dims,
                            sv.model.h, st.waiting, self._spare)
            self._listed = sv.sorts
        return self.list

    def compute_forces(self, dt=0.0):
        """Density, pressure and forces at the current positions (``dt``: the step being
        taken, for plastic creep)."""
        sv = self.solver
        m, st = sv.model, sv.state
        mats = m.materials
        cs, dims = sv.sorter.cell_start, sv.grid.dims
        w = sv.walls
        # density: fluid and wall particles (Mueller 2005 number density)
        if not self.tension:
            fluid.density(st.x, st.cells, st.mass, cs, w.x, w.cell_start, w.near, dims, m.h,
                          st.rho, st.delta)
        else:  # with the pair list surface tension walks
            self.list.build(st.x, st.cells, cs, w, dims, m.h, st.waiting, st.delta)
            self._listed = sv.sorts
            np.multiply(st.mass, st.delta, out=st.rho)
        # which body particles touch anything but their own body (all fluid does)
        sv.find_contacts()
        # pressure: equation of state (Solenthaler 2007, Eq. 9), fluid and walls
        fluid.pressure(st.rho, st.delta, st.material, st.rest_rho, mats.gas_constant,
                       st.p, st.pd, st.vol)
        w.update(st.x, cs, dims, m)
        # forces: pressure, viscosity, gravity (Eqs. 7-8)
        fluid.forces(st.x, st.v, st.cells, st.mass, st.vol, st.pd, st.mu, st.body_id,
                     st.shield, st.contact, cs, w.x,
                     w.cell_start, w.vol, w.pd, w.near, dims, m.h, m.v0, m.wall_friction,
                     m.gravity, st.a)
        # forces: surface tension and adhesion (Akinci 2013), where a material sets them
        if self.tension:
            sv.surface_tension.add(st, self.list, w, m, st.a)
        # forces: elastic bodies (Solenthaler 2007 §Elastic Bodies)
        sv.elastic.forces(st, dt)

    def prime(self):
        """Forces of the initial state, needed by the first half kick."""
        sv = self.solver
        sv.sort_particles()
        self.compute_forces()
        sv.rigid.prime(sv.state)

    def choose_dt(self, vmax, amax):
        """dt <= cfl s / (c + |v|max), the force and the viscous bounds (integrate.py), and
        surface tension's (sim/surface_tension.py)."""
        m = self.solver.model
        return min(integrate.stable_dt(vmax, amax, m.sound_speed, m.nu_max, m.spacing, m.cfl,
                                       m.dt_min, m.dt_max),
                   self.solver.surface_tension.bound(self.solver.state))

    def step(self, dt):
        """Advance by ``dt`` seconds with kick-drift-kick Leap-Frog."""
        sv = self.solver
        m, st = sv.model, sv.state
        # objects due are released, emitters' layers due leave their outlets
        sv.release_and_emit()
        # integrate (first half): v += a dt/2, x += v dt
        integrate.kick_drift(st.x, st.v, st.a, dt, st.movable)
        # rigid bodies (first half): P, L += (F, tau) dt/2; move bodies and their particles
        sv.rigid.drift(st, dt, sv.time + dt)
        # neighbours: resort by grid cell
        sv.sort_particles()
        # density -> pressure -> forces (fluid, elastic)
        self.compute_forces(dt)
        # heat (sub-cycled: diffusion, sources, cooling, Eq. 21) -> phase change
        sv.heat_and_phase(dt, sv.time + dt)
        # integrate (second half): v += a dt/2
        integrate.kick(st.v, st.a, dt, st.movable)
        # rigid bodies (second half): sum F, tau over each body; P, L += (F, tau) dt/2
        sv.rigid.kick(st, dt)
        # fracture: over-stretched bonds break, bodies are recounted
        sv.broken_bonds += sv.fracture()
        # boundaries: splashes over the walls of an open tank settle outside it
        sv.fixed += boundary.retire_escaped(st.x, st.v, st.a, st.movable, st.phase,
                                            st.escaped, m.lo, m.hi, m.h, m.spacing,
                                            m.open_top)

    def stats(self):
        """What the progress line and the frame attributes report of the last step."""
        return {}


__all__ = ["WCSPH"]
