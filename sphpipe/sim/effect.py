"""The effect protocol and the step context (docs/architecture.md).

An *effect* is one physical effect of a run (surface tension, elastic forces, heat
diffusion, ambient cooling, phase change, releases, emitters, ...): a peer of the other
effects, owned by the solver, never reached through another effect. Each implements the
hooks of :class:`Effect` it needs; the time-step strategies (sim/solvers/) call the hooks
of all effects at fixed stages of a step, through :class:`Effects`, in the order the
solver lists them:

1. ``before_step(ctx)``: at the start of a step (releases, emitters' layers leaving).
2. ``bounds(ctx)``: this effect's bounds on the step, ``{name: seconds}``; the step is the
   least entry of one table (the strategy's own bounds and every effect's), and its name
   is what the frames report as ``step_bound``.
3. ``forces(ctx, acc)``: ``acc += `` this effect's acceleration at the step's positions.
4. ``heating(ctx, t, rate)``: ``rate += `` this effect's dT/dt (K/s) at time ``t``, for the
   heat pass (which integrates temperature over every effect's heating, sim/thermal/heat.py);
   ``heat_interval()``: the longest heat sub-step its heating is stable for (s).
5. ``update(ctx)``: after the forces at the step's positions (the heat pass, phase
   change from the new temperatures).
6. ``after_step(ctx)``: at the end of a step (fractured bonds, splashes over an open
   top).
7. ``on_bonds_changed(ctx, edited)``: after any bond or phase edit (``edited``: the pids
   around it, or None for all): geometry, masks and bodies follow.
8. ``on_membership_changed(ctx)``: particles stopped being held (a release): the bodies
   are recounted, no bond changed.

``update`` and ``after_step`` return None (no edit), the pids around their bond edits,
or True (edits anywhere); every effect then follows through ``on_bonds_changed`` before
the next effect's hook runs.
"""

import math


class StepContext:
    """What a step hands to its stages and effects instead of the solver itself.

    Attributes
    ----------
    model : the frozen Model; state : the particle State (solver order).
    walls : boundary.Walls; grid : neighbours.Grid; sorter : neighbours.SortedGrid (its
        ``cell_start`` is the current sort's).
    sort : neighbours.ParticleSort: ``sort()`` reorders the state by cell, ``sort.count``
        counts the sorts (a pair list built at another count is stale).
    pair_list : callable() -> the pair list (sim/neighbours/pair_list.py) at the current sort.
    t : time at the start of the step (s); dt : the step (s), 0 while priming.
    effects : the run's Effects.
    flush : bool, the update stage must bring temperatures up to ``t + dt`` now (before a
        frame), whatever the heat pass's sub-cycling has pending.
    heated : bool, set by the update stage's heat pass: temperatures changed this step.
    """

    __slots__ = ("model", "state", "walls", "grid", "sorter", "sort", "pair_list", "t", "dt",
                 "effects", "flush", "heated")

    def __init__(self, model, state, walls, grid, sort, effects):
        self.model, self.state, self.walls = model, state, walls
        self.grid, self.sort, self.sorter, self.effects = grid, sort, sort.sorter, effects
        self.pair_list = None
        self.t = 0.0
        self.dt = 0.0
        self.flush = False
        self.heated = False


class Effect:
    """One physical effect; every hook is optional (the defaults do nothing)."""

    name = "effect"

    def before_step(self, ctx):
        """Start of a step."""

    def bounds(self, ctx):
        """{name: seconds}: this effect's bounds on the step."""
        return {}

    def forces(self, ctx, acc):
        """acc += this effect's acceleration (m/s^2) at the step's positions."""

    def heating(self, ctx, t, rate):
        """rate += this effect's dT/dt (K/s) at time t (a heat sub-step)."""

    def heat_interval(self):
        """The longest heat sub-step this effect's heating is stable for (s)."""
        return math.inf

    def heats(self):
        """Whether this effect contributes to the temperatures (heating)."""
        return False

    def update(self, ctx):
        """After the forces, at the step's positions. Returns edited pids or None."""
        return None

    def after_step(self, ctx):
        """End of a step. Returns edited pids or None."""
        return None

    def on_bonds_changed(self, ctx, edited):
        """After a bond or phase edit around the pids ``edited`` (None: all)."""

    def on_membership_changed(self, ctx):
        """Particles stopped being held (bonds unchanged)."""


class Effects:
    """The run's effects in order, each also an attribute by its name."""

    def __init__(self, effects):
        self.order = list(effects)
        self.names = [e.name for e in self.order]
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"effect names repeat: {self.names}")

    def __getattr__(self, name):
        for e in self.__dict__.get("order", ()):
            if e.name == name:
                return e
        raise AttributeError(name)

    def before_step(self, ctx):
        for e in self.order:
            e.before_step(ctx)

    def bounds(self, ctx):
        """Every effect's bounds, one table."""
        table = {}
        for e in self.order:
            table.update(e.bounds(ctx))
        return table

    def forces(self, ctx, acc):
        for e in self.order:
            e.forces(ctx, acc)

    def heating(self, ctx, t, rate):
        for e in self.order:
            e.heating(ctx, t, rate)

    def heat_interval(self):
        return min((e.heat_interval() for e in self.order), default=math.inf)

    def heats(self):
        return any(e.heats() for e in self.order)

    def update(self, ctx, skip=()):
        """The update stage; ``skip``: names of effects left out."""
        return self._edits(ctx, "update", skip)

    def after_step(self, ctx):
        return self._edits(ctx, "after_step")

    def _edits(self, ctx, hook, skip=()):
        """Run ``hook`` of each effect; after each that edits bonds, every effect follows
        (on_bonds_changed) before the next one runs. Returns whether any edited."""
        any_edit = False
        for e in self.order:
            if e.name in skip:
                continue
            edited = getattr(e, hook)(ctx)
            if edited is not None:
                self.bonds_changed(ctx, None if edited is True else edited)
                any_edit = True
        return any_edit

    def bonds_changed(self, ctx, edited):
        for e in self.order:
            e.on_bonds_changed(ctx, edited)

    def membership_changed(self, ctx):
        for e in self.order:
            e.on_membership_changed(ctx)


def scheduled(intervals, t):
    """Whether a schedule ((start, end), ...) of a scene key is on at time ``t`` (s);
    None: always on."""
    if intervals is None:
        return True
    return any(a <= t < b for a, b in intervals)
