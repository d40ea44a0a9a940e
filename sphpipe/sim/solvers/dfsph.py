"""Divergence-free SPH (Bender & Koschier 2015, 2017): an incompressible pressure solver,
so the step is bound by the flow speed, not by the speed of sound.

The step (semi-implicit Euler, as SPlisHSPlasH's TimeStepDFSPH): neighbours and the
number density at the new positions -> the divergence-free solve on the velocities ->
non-pressure forces (gravity, viscosity, elastic, contact between bodies) -> predicted
velocities -> the constant-density solve -> heat and phase change -> positions.
The numerics are in :mod:`sphpipe.sim.fluid.incompressible`; liquid is the solves' unknown,
walls and bodies their boundary, and the bodies take the reaction of the liquid's
pressure (rigid ones as a force and torque on the body).

Bodies still meet bodies and walls through the equation of state's contact pressure (k
of their material) and carry their explicit elastic forces: while an elastic body can
move, or a moving body touches a wall or another body, the step also keeps the bound of
those (the P-wave or contact speed, as WCSPH's). With implicit elasticity this step owns
the backward-Euler elastic solve (sim/solids/implicit_elastic.py). The effects' hooks
(sim/effect.py) run at their stages of the step.
"""

import math

import numpy as np

from .. import integrate
from ..fluid import equation_of_state as fluid
from ..fluid import incompressible as inc
from ..model import lattice_distances
from ..solids.implicit_contact import ImplicitContact
from ..solids.corotated import CorotatedElasticity
from ..solids.implicit_elastic import ImplicitElasticity
from ..neighbours.pair_list import NeighbourList
from ...phases import Phase
from ..fluid.viscosity import ImplicitViscosity
from ..registry import ANY, SCRATCH, SOLVER, TABLE


class DFSPH:
    """The divergence-free time step over a :class:`~sphpipe.sim.effect.StepContext`."""

    # per-particle arrays (sim/registry.py): the step's, by solver index (the warm starts
    # kappa and kappa_v are the state's, which the sort carries)
    PARTICLE_ARRAYS = {
        **{k: (SOLVER, SCRATCH) for k in ("in_solve", "bsum", "wsum", "inv_alpha", "touch",
                                           "err", "increment", "react")},
        "_no_one": (ANY, TABLE),
    }

    name = "dfsph"
    MIN_DENSITY_ITERATIONS = 2     # SPlisHSPlasH's minimum for the constant-density solve
    MIN_DIVERGENCE_ITERATIONS = 1
    # share of last step's pressure each solve starts from (SPlisHSPlasH's 0.5): the
    # increments are never negative, so a carried pressure must fade to follow the flow
    WARM_START = 0.5
    WARM_START_V = 0.5
    # largest start-of-step compression one constant-density solve removes (incompressible.
    # errors): 1%, the density error the solver promises to stay within, and at most
    # COMPRESSION_RATE dt. Removing a compression c within one step moves particles apart
    # at c s / dt: a solid that melts where it pressed on the floor (the foot of a wax ball,
    # 2% under its weight through the contact pressure) was pushed out at 0.66 m/s in the
    # 0.1 ms steps of rigid contact; at 10 /s (1% per ms, what the 1% cap gives at a 1 ms
    # step) an overlap leaves at no more than 10 s per second, 0.04 m/s at 4 mm.
    COMPRESSION_CAP = 0.01
    COMPRESSION_RATE = 10.0
    # a solve also goes on while any particle's predicted error exceeds 1%, besides the
    # mean (measured on the 39k dam break: 271 steps to 0.5 s without it, 266 with it, at
    # 4.4 and 5.0 density iterations; the largest compression, 21% in a corner, unchanged)
    MAX_ERROR = 0.01
    # the liquid's viscosity backward in time (sim/fluid/viscosity.py) on the steps where the
    # explicit diffusion limit 0.125 s^2 / nu would be the bound: a viscous melt does not
    # bound the step, and a step within the limit keeps the cheaper explicit force (the
    # CG iterations cost 30 ms of a 75 ms step on fig11 at full scale, where the limit
    # and dt_max are both 1 ms)
    IMPLICIT_VISCOSITY = True

    def __init__(self, ctx):
        self.ctx = ctx
        m, n = ctx.model, ctx.state.n
        fx = ctx.effects
        self.rigid, self.elastic = fx.rigid, fx.elastic
        # implicit elasticity: the backward-Euler solve of the elastic forces, this step's
        self.elastic_solve = None
        if m.elasticity in ("implicit", "corotated"):
            strategy = (CorotatedElasticity if m.elasticity == "corotated"
                        else ImplicitElasticity)
            self.elastic_solve = strategy(self.elastic, self.elastic.gamma, m.elastic_tolerance,
                                          m.elastic_iterations)
            self.elastic.solved = True
        self.list = NeighbourList(n)
        self.viscosity = ImplicitViscosity(n)
        self.in_solve = np.zeros(n, dtype=np.bool_)  # the particles the solves move
        self.bsum = np.zeros((3, n))
        self.wsum = np.zeros((3, n))
        self.inv_alpha = np.zeros(n)
        self.moving_bodies = False   # bodies that move take part in the solve this step
        self.touch = np.zeros(n, dtype=np.bool_)
        self._share = np.zeros(0)  # per rigid body: liquid neighbours / mass (1/kg)
        self.implicit = False  # this step's liquid viscosity is implicit (bounds)
        self.err = np.zeros(n)
        # implicit elasticity: the contact stiffness of elastic particles
        self.contact = ImplicitContact(n) if self.elastic_solve is not None else None
        self._no_one = np.zeros(n, dtype=np.bool_)
        self.increment = np.zeros(n)  # a solve's pressure increment p / delta^2 (Pa m^6)
        self.react = np.zeros((3, n))
        # divergence-free solve only where a particle has 3/4 of a lattice's neighbours
        self.nmin = int(0.75 * (np.count_nonzero(lattice_distances(m.spacing, m.h) < m.h) - 1))
        # signal speeds of bodies (they meet walls and bodies through the equation of
        # state, and elastic ones carry explicit elastic waves): sqrt(k) of the materials
        # that can be solid, the P-wave speed sqrt((lambda + 2G) / rho0) of elastic ones
        mats = m.materials
        can_solid = (mats.solid_kind > 0) if mats.solid_kind is not None else np.zeros(
            len(mats.names), bool)
        if mats.elastic is not None:
            can_solid = can_solid | mats.elastic
        self.contact_speed = float(np.sqrt(mats.gas_constant[can_solid]).max(initial=0.0))
        self.wave_speed = mats.wave_speed  # elastic materials and rigid ones that soften
        self.touching = False
        # the frames' pressure: the steps' pressure averaged since the last frame
        # (incompressible.frame_pressure); ``window`` the time summed, ``restart`` set when
        # a frame was reached (end_frame), so that the next step begins a new mean
        self.window = 0.0
        self.restart = True
        self.last = {"density_iterations": 0, "divergence_iterations": 0,
                     "viscosity_iterations": 0, "elastic_iterations": 0,
                     "density_error": 0.0, "divergence_error": 0.0,
                     "compression_mean": 0.0, "compression_max": 0.0}

    # -- pieces ------------------------------------------------------------------------
    def neighbours(self):
        """Sort by cell, build the pair list, number density, roles, EOS, factors."""
        ctx = self.ctx
        m, st = ctx.model, ctx.state
        ctx.sort()
        self.list.build(st.x, st.cells, ctx.sorter.cell_start, ctx.walls, ctx.grid.dims, m.h,
                        st.waiting, st.delta)
        np.multiply(st.mass, st.delta, out=st.rho)
        inc.roles(st.body_id, st.movable, st.waiting, self.in_solve)
        # equation of state: the contact pressure of bodies against bodies and walls
        fluid.pressure(st.rho, st.delta, st.material, st.rest_rho, m.materials.gas_constant,
                       st.p, st.pd, st.vol)
        nl = self.list
        rb = self.rigid
        if len(self._share) != rb.count:
            self._share = np.zeros(rb.count)
            self._seen = np.zeros(rb.count, dtype=np.int64)
            self._count = np.zeros(rb.count, dtype=np.int64)
        if rb.count:
            inc.rigid_shares(nl.off, nl.end, nl.nbr, self.in_solve, st.rigid_id, rb.mass,
                             self._seen, self._count, self._share)
        inc.factors(nl.off, nl.end, nl.nbr, nl.grad, nl.boff, nl.bend, nl.bgrad, self.in_solve,
                    st.movable, st.mass, st.rigid_id, self._share, self.bsum, self.wsum,
                    self.inv_alpha)
        self.moving_bodies = inc.free_solids(st.body_id, st.movable, st.rigid_id)
        # with implicit elasticity the contact of elastic particles is implicit too (its
        # stiffness joins the elastic solve): only rigid bodies' contact bounds the step
        self.touching = self.moving_bodies and inc.body_contacts(
            nl.off, nl.end, nl.nbr, nl.boff, nl.bend, st.body_id,
            st.movable if self.elastic_solve is None else self._no_one, st.rigid_id,
            rb.driven, self.in_solve, self.touch)

    def pair_list(self):
        """The pair list of this step (built by :meth:`neighbours` after the cell sort;
        after the step's drift, at the frame's closing heat pass, its pairs are those at
        the step's start and their distances are taken anew)."""
        return self.list

    def apply(self, increment, dt, total):
        """One pressure increment: the liquid's velocities, then the bodies' response to
        it (elastic particles each, rigid bodies through their force and torque, seen by
        the liquid as mass M/n in the factors); total += increment."""
        P = increment
        st, nl = self.ctx.state, self.list
        inc.kick(nl.off, nl.end, nl.nbr, nl.grad, self.in_solve, self.bsum, st.mass, P, dt, st.v, total)
        if self.moving_bodies:
            inc.reaction(nl.off, nl.end, nl.nbr, nl.grad, self.in_solve, st.mass, P, self.react)
            integrate.accelerate(st.v, self.react, dt, st.movable)  # v += dt a
            self.rigid.impulse(st, self.react, dt)

    def pressure_solve(self, dt, divergence, warm):
        """One of the two solves on the velocities (liquid and bodies). Returns
        (iterations, mean error reached)."""
        m, st = self.ctx.model, self.ctx.state
        nl = self.list
        total = warm  # kappa or kappa_v: last step's P dt^2 (P dt), the warm start
        share = self.WARM_START_V if divergence else self.WARM_START
        np.multiply(total, share / (dt if divergence else dt * dt), out=self.increment)
        total[:] = 0.0
        if share > 0.0:
            self.apply(self.increment, dt, total)
        tol = m.divergence_tolerance if divergence else m.density_tolerance
        least = self.MIN_DIVERGENCE_ITERATIONS if divergence else self.MIN_DENSITY_ITERATIONS
        it = 0
        while True:
            e, worst = inc.errors(nl.off, nl.end, nl.nbr, nl.grad, st.v, self.in_solve, self.wsum, st.delta,
                           self.inv_alpha, self.list.count, self.nmin, m.v0, dt,
                           divergence, min(self.COMPRESSION_CAP, self.COMPRESSION_RATE * dt),
                           self.err, self.increment)
            if (it >= least and e <= tol and worst <= self.MAX_ERROR) or it >= m.max_iterations:
                break
            self.apply(self.increment, dt, total)
            it += 1
        if not divergence:
            inc.solved_pressure(self.in_solve, total, st.pd)
        # kept as P dt^2 (P dt) for the next step's warm start
        total *= dt if divergence else dt * dt
        return it, e

    def viscous_solve(self, dt):
        """The liquid's viscosity over dt, implicit (sim/fluid/viscosity.py); the bodies it
        touches take the opposite pair forces (elastic particles each, rigid bodies as a
        force and torque). Returns the iterations."""
        if not self.implicit:
            return 0
        m, st = self.ctx.model, self.ctx.state
        it = self.viscosity.solve(st, self.list, self.ctx.walls, self.in_solve, m.h, m.v0,
                                  m.wall_friction, dt, self.react)
        if self.moving_bodies:
            integrate.accelerate(st.v, self.react, dt, st.movable)  # v += dt a
            self.rigid.impulse(st, self.react, dt)
        return it

    def non_pressure_forces(self, dt):
        """Gravity, viscosity, contact between bodies, then the effects' forces (surface
        tension and adhesion, explicit elastic forces) -> state.a; with implicit
        elasticity the backward-Euler elastic solve last."""
        ctx = self.ctx
        m, st = ctx.model, ctx.state
        nl, w = self.list, ctx.walls
        inc.non_pressure(st.x, st.v, nl.off, nl.end, nl.nbr, nl.grad, nl.boff, nl.bend, nl.bnbr, nl.bgrad,
                         w.x, st.mass, st.vol, st.pd, st.mu, st.body_id, st.shield,
                         self.in_solve, m.h, m.v0, m.wall_friction, m.gravity, self.implicit, st.a)
        # the effects: surface tension and adhesion (Akinci 2013) where a material sets
        # them, the explicit elastic forces (left out while the solve below has them)
        ctx.effects.forces(ctx, st.a)
        if self.elastic_solve is not None and dt > 0.0:
            # elastic forces backward in time, the other forces as their load, with the
            # stiffness of the contact forces on elastic particles (implicit_contact.py)
            self.contact.build(st, nl, self.in_solve, m.materials.gas_constant,
                               int(Phase.ELASTIC))
            self.elastic_solve.step(st, dt, self.contact, self._free_rigid_bodies())
            self.last["elastic_iterations"] = self.elastic_solve.iterations

    def _free_rigid_bodies(self):
        """Per pid, the index of the rigid body a particle belongs to where that body
        moves freely (not on a path), else -1: the bodies an elastic solve may take in."""
        rb = self.rigid
        if not rb.count:
            return None
        lab = rb.body_of_pid
        if not rb.driven.any():
            return lab
        out = lab.copy()
        sel = out >= 0
        out[sel] = np.where(rb.driven[out[sel]], -1, out[sel])
        return out

    # -- the strategy ------------------------------------------------------------------
    def prime(self):
        """Neighbours and non-pressure forces of the initial state (the first dt)."""
        self.ctx.dt = 0.0
        self.neighbours()
        self.non_pressure_forces(0.0)
        self.rigid.prime(self.ctx.state)

    def bounds(self, vmax, amax):
        """This solver's bounds on the step (s): ``flow``, cfl s / |v|max (Bender &
        Koschier's CFL), or WCSPH's bound on a signal speed c where one acts: ``elastic``,
        the P-wave speed while an elastic body moves (explicit elasticity), ``contact``,
        sqrt(k) of the solids while a moving body touches a wall or another body;
        ``force``, 0.25 sqrt(s / |a|max) over the particles that move on their own and
        each rigid body as a whole (the pair forces inside a body cancel);
        ``viscosity``, 0.125 s^2 / nu unless the liquid's viscosity goes implicit this
        step (it does where that bound would be the least); ``dt_max``."""
        m, st = self.ctx.model, self.ctx.state
        c = 0.0
        signal = "flow"
        if (self.wave_speed > 0.0 and self.elastic_solve is None
                and inc.free_elastic(st.body_id, st.movable, st.waiting)):
            c, signal = max(self.wave_speed, self.contact_speed), "elastic"
        elif self.touching:
            c, signal = self.contact_speed, "contact"
        if c == 0.0 and vmax == 0.0:
            vmax = 1e-300
        amax = max(inc.free_acceleration(st.a, st.movable), self.rigid.max_acceleration(st))
        bounds = {signal: m.cfl * m.spacing / (c + vmax), "dt_max": m.dt_max}
        if amax > 0.0:
            bounds["force"] = 0.25 * math.sqrt(m.spacing / amax)
        # the liquid's viscosity goes implicit when its explicit bound would be the
        # least; while an elastic body moves the bound stays (its particles are explicit)
        viscous = 0.125 * m.spacing * m.spacing / m.nu_max if m.nu_max > 0.0 else math.inf
        others = min(bounds.values())
        self.implicit = (self.IMPLICIT_VISCOSITY and signal != "elastic"
                         and viscous < others)
        if not self.implicit and m.nu_max > 0.0:
            bounds["viscosity"] = viscous
        return bounds

    def step(self, dt):
        ctx = self.ctx
        m, st, fx = ctx.model, ctx.state, ctx.effects
        # effects at the start: objects due are released, emitters' layers leave
        fx.before_step(ctx)
        # neighbours: cell sort, pair list, number density, the solves' factors
        self.neighbours()
        self.last["compression_mean"], self.last["compression_max"] = inc.compression(
            self.in_solve, st.delta, m.v0)
        # divergence-free solve: D rho / Dt = 0 for the velocities at the new positions
        iv, ev = self.pressure_solve(dt, True, st.kappa_v)
        # non-pressure forces: gravity, viscosity, body contact, the effects', elastic
        self.non_pressure_forces(dt)
        # predicted velocities: v* = v + dt a (particles and rigid bodies)
        integrate.accelerate(st.v, st.a, dt, st.movable)
        self.rigid.impulse(st, st.a, dt)
        # viscosity of the liquid, backward Euler; bodies take the reaction
        iw = self.viscous_solve(dt)
        # constant-density solve on v*
        idn, ed = self.pressure_solve(dt, False, st.kappa)
        # the pressure both solves applied, into the frame's mean (state.p)
        self.window = dt if self.restart else self.window + dt
        inc.frame_pressure(self.in_solve, st.kappa_v, st.kappa, st.delta, dt, self.restart,
                           self.window, st.p, st.p_sum)
        self.restart = False
        # update: heat (sub-cycled, Eq. 21) -> phase change
        fx.update(ctx)
        # integrate positions: x += v dt; rigid bodies move with their momenta
        integrate.drift(st.x, st.v, dt, st.movable)
        self.rigid.move(st, dt, ctx.t + dt)
        # effects at the end: fracture (bodies recounted), splashes over an open top
        fx.after_step(ctx)
        self.last.update(density_iterations=idn, divergence_iterations=iv, viscosity_iterations=iw,
                         density_error=ed, divergence_error=ev)

    def end_frame(self):
        """A frame time is reached (Solver.advance_to): state.p holds the mean pressure
        since the last frame; the next step begins the next frame's mean."""
        self.restart = True

    def stats(self):
        """Iterations and errors of the last step (progress line, frame attributes)."""
        return self.last
