"""The solid bodies of a run (Solenthaler 2007 §Elastic Bodies, "body neighbours"): the
bond table over elastic and rigid particles, which particles are solid and held, and the
bodies as connected components of the bond graph. A peer of the elastic forces
(:mod:`sphpipe.sim.solids.elastic_forces`, which read the same bond table) and of the rigid
bodies (:mod:`sphpipe.sim.solids.rigid`, whose membership :meth:`SolidBodies.recount` sets);
the solver owns all three. Arrays are kept in output (pid) order, so the bond table
never follows the cell sort: ``where`` (the sort's) maps a pid to its current solver
index.

Bodies: every solid particle is bonded at the start to the solid particles of its own
object (and of objects joined to it by ``bonded_to``) within h. A body (``State.body_id``,
the frames' ``body_id``; kept there only) is a connected component of the whole bond
graph: a rigid core in an elastic shell is one body. Rigid bodies are the components over rigid-rigid bonds only.
"""

import numpy as np

from ...phases import Phase
from . import elastic
from ..effect import Effect
from ..registry import PID, SCRATCH, TABLE


class SolidBodies(Effect):
    """The bond table, solid masks and bodies of one run.

    Attributes (N particles, B bond slots)
    --------------------------------------
    bonds : bonds.Bonds (CSR by pid, with free slots when phase change can add bonds).
    is_elastic, is_rigid, is_solid : (N,) bool by pid, from the particles' phases.
    where : (N,) int64, the solver index of each pid: the cell sort's own
        (neighbours.sort.ParticleSort.where, refreshed in place by every sort), identity
        where there is no sort.

    As an effect (sim/effect.py): after any bond edit or release, the masks and the
    bodies follow (:meth:`on_bonds_changed`, :meth:`on_membership_changed`).
    """

    # per-particle arrays (sim/registry.py), by pid; ``where`` is the sort's map
    PARTICLE_ARRAYS = {
        **{k: (PID, TABLE) for k in ("material", "is_elastic", "is_rigid", "is_solid",
                                     "_object_of_pid")},
        "where": (PID, SCRATCH),
    }

    name = "bodies"

    # bond slots per particle when phase change can add bonds: a particle has 26 bond
    # neighbours on the lattice, about 34 in a disordered liquid at rest density
    CAPACITY = 44

    def __init__(self, model, state, rigid, where=None):
        mats = model.materials
        self.rigid = rigid  # the rigid bodies whose membership recount sets
        n = state.n
        mat = state.in_output_order("material")
        self.material = np.ascontiguousarray(mat, dtype=np.int64)
        self.changes_phase = bool(mats.changes_phase)
        self.set_masks(state.in_output_order("phase"))
        obj = state.in_output_order("object_id")
        group = (np.asarray(model.object_group)[obj] if model.object_group is not None
                 else obj)
        key = np.where(self.is_solid, group, -1)
        capacity = None
        if mats.changes_phase:
            capacity = np.where(mats.solid_kind[mat] > 0, self.CAPACITY, 0)
        self.bonds = elastic.bond_table(state.in_output_order("x").T, key, model.h, capacity)
        self.where = np.arange(n, dtype=np.int64) if where is None else where
        self._paths = model.object_paths
        self._object_of_pid = obj

    def set_masks(self, phase_by_pid):
        """Which particles are elastic, rigid, solid, from their phases (by pid)."""
        self.is_elastic = phase_by_pid == Phase.ELASTIC
        self.is_rigid = phase_by_pid == Phase.RIGID
        self.is_solid = self.is_elastic | self.is_rigid
        self.has_solids = bool(self.is_solid.any()) or self.changes_phase

    def on_bonds_changed(self, ctx, edited):
        """Masks from the phases, then the bodies from the edited bonds."""
        self.set_masks(ctx.state.in_output_order("phase"))
        self.recount(ctx.state)

    def on_membership_changed(self, ctx):
        """Particles no longer held (a release) join their rigid bodies."""
        self.recount(ctx.state)

    def recount(self, state):
        """Bodies from the current bonds (after a bond change) into ``state.body_id``; the
        rigid bodies ``rigid`` (sim/solids/rigid.py) are rebuilt where their membership changed
        (mass, inertia and momenta from their particles' current state: a merge or split
        conserves P and L), else they go on as integrated."""
        b, rigid = self.bonds, self.rigid
        state.body_id[:] = elastic.components(b, self.is_solid)[state.pid]
        was_rigid = state.rigid_id >= 0
        # held particles (State.held: fixed, clamped, not yet released) stay out of them
        labels = elastic.components(b, self.is_rigid & ~state.in_output_order("held"))
        if not np.array_equal(labels, rigid.body_of_pid):
            paths = []
            for r in range(int(labels.max()) + 1 if labels.size else 0):
                first = int(np.flatnonzero(labels == r)[0])
                paths.append(None if self._paths is None
                             else self._paths[self._object_of_pid[first]])
            rigid.rebuild(state, labels, paths)
            rigid.prime(state)
        # rigid particles move with their body; particles that left one move on their own
        now_rigid = state.rigid_id >= 0
        state.movable[now_rigid] = False
        state.movable[was_rigid & ~now_rigid & ~state.held] = True
