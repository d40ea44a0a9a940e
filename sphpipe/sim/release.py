"""Objects held until their release time (scene key ``objects.release_time``): at it,
their particles move with the object's velocity and angular velocity about their centre
of mass, and solid ones join their bodies (a bond-graph change: the bodies follow)."""

from .effect import Effect
from .model import object_motion


class Releases(Effect):
    """The objects still waiting for their release time, earliest first."""

    name = "releases"

    def __init__(self, model):
        rel = model.object_release or ()
        self.pending = sorted((t, oid) for oid, t in enumerate(rel) if t > 0)
        self._velocity = model.object_velocity

    def before_step(self, ctx):
        """Release every object whose time has come by the start of this step."""
        edited = False
        while self.pending and self.pending[0][0] <= ctx.t + 1e-12:
            self.release(ctx.state, self.pending.pop(0)[1])
            edited = True
        if edited:
            ctx.effects.membership_changed(ctx)

    def release(self, state, oid):
        """Let object ``oid`` go (its particles move from now on)."""
        sel = state.object_id == oid
        vel = self._velocity[oid]
        state.v[:, sel] = object_motion(state.x[:, sel], vel[:3], vel[3:])
        state.movable[sel] = True
        state.held[sel] = False
