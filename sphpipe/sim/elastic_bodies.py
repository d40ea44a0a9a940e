"""The solid bodies of a run: the bond table over elastic and rigid particles, the
per-particle elastic state, the rigid bodies, and the calls the time step makes (elastic
forces, fracture). The numerics are in :mod:`sphpipe.sim.elastic` and
:mod:`sphpipe.sim.rigid`; this class only arranges arrays, all kept in output (pid) order
so that the bond table never has to follow the cell sort: ``where`` maps a pid to its
current solver index.

Bodies: every solid particle is bonded at the start to the solid particles of its own
object (and of objects joined to it by ``bonded_to``) within h. ``body`` (the frames'
``body_id``) is a connected component of the whole bond graph: a rigid core in an elastic
shell is one body. Rigid bodies are the components over rigid-rigid bonds only; elastic
forces act across bonds between a rigid and an elastic particle (the rigid particle's
stress is zero, so each bond pair stays antisymmetric).
"""

import numpy as np
from numba import njit, prange

from ..phases import Phase
from . import elastic
from .rigid import RigidBodies



@njit(cache=True, parallel=True)
def scale_moduli(pid, stiff, lam_max, shear_max, lam, shear):
    """lam, shear (by pid) = the material's values times each particle's stiffness."""
    for i in prange(pid.shape[0]):
        p = pid[i]
        lam[p] = lam_max[p] * stiff[i]
        shear[p] = shear_max[p] * stiff[i]


@njit(cache=True)
def force_receivers(offsets, nbr, active, is_rigid, is_elastic):
    """Pids that receive elastic forces: the elastic ones and the rigid ones bonded to an
    elastic particle (a rigid-elastic join)."""
    n = offsets.shape[0] - 1
    take = is_elastic.copy()
    for i in range(n):
        if is_rigid[i]:
            for b in range(offsets[i], offsets[i + 1]):
                if active[b] and is_elastic[nbr[b]]:
                    take[i] = True
                    break
    return np.flatnonzero(take).astype(np.int64)


class ElasticBodies:
    """Everything bonded of one run (elastic bodies, and the membership of rigid ones).

    Attributes (N particles, E of them elastic, B bonds)
    ----------------------------------------------------
    pids : (E,) int64, pids of the elastic particles (strain and stress).
    force_pids : (F,) int64, pids that receive elastic forces: the elastic ones and the
        rigid ones bonded to an elastic particle.
    bonds : elastic.Bonds.
    eps_p : (6, N) plastic strain; piola : (N, 9) P = F sigma (Pa), row-major per particle;
    strain : (N,) von Mises equivalent strain (-); energy : (N,) strain energy density
    (J/m^3; times bonds.vol gives J).
    body : (N,) int32 body id per pid (-1 for liquid particles).
    rigid : RigidBodies.
    """

    # bond slots per particle when phase change can add bonds: a particle has 26 bond
    # neighbours on the lattice, about 34 in a disordered liquid at rest density
    CAPACITY = 44

    def __init__(self, model, state):
        mats = model.materials
        n = state.n
        mat = state.in_output_order("material")
        self.model = model
        self.h = model.h
        self.mass = np.ascontiguousarray(state.in_output_order("mass"), dtype=np.float64)
        self.material = np.ascontiguousarray(mat, dtype=np.int64)
        self._set_masks(state.in_output_order("phase"))
        obj = state.in_output_order("object_id")
        group = (np.asarray(model.object_group)[obj] if model.object_group is not None
                 else obj)
        key = np.where(self.is_solid, group, -1)
        capacity = None
        if mats.changes_phase:
            capacity = np.where(mats.solid_kind[mat] > 0, self.CAPACITY, 0)
        self.bonds = elastic.bond_table(state.in_output_order("x").T, key, model.h, capacity)
        self.correct_table = (np.zeros(n, dtype=bool) if mats.correction is None
                              else mats.correction[mat])
        self.rest_volume = self.mass / mats.rest_density[mat]

        def table(name, fill):
            t = getattr(mats, name)
            return np.ascontiguousarray(t[mat] if t is not None else np.full(n, fill),
                                        dtype=np.float64)

        self.lam_max = table("lame_lambda", 0.0)
        self.shear_max = table("shear_modulus", 0.0)
        self.lam = self.lam_max.copy()
        self.shear = self.shear_max.copy()
        self.yield_strain = table("elastic_limit", np.inf)
        self.plastic_limit = table("plastic_limit", np.inf)
        self.creep = table("creep", 0.0)
        self.damping = table("damping", 0.0)
        self.fracture_limit = table("fracture_limit", np.inf)
        self.eps_p = np.zeros((6, n))
        self.eps_prev = np.zeros((6, n))
        self.piola = np.zeros((n, 9))
        self.strain = np.zeros(n)
        self.energy = np.zeros(n)
        self.where = np.arange(n, dtype=np.int64)
        self.broken = np.zeros(len(self.bonds.nbr), dtype=np.bool_)
        self.rigid = RigidBodies(n, model.spacing)
        self._paths = model.object_paths
        self._object_of_pid = obj
        # held (fixed, clamped) particles stay put and out of rigid bodies
        self.held = ~state.in_output_order("movable")
        self.update_moduli(state)
        self._geometry()
        self.recount(state)

    def _set_masks(self, phase_by_pid):
        self.is_elastic = phase_by_pid == Phase.ELASTIC
        self.is_rigid = phase_by_pid == Phase.RIGID
        self.is_solid = self.is_elastic | self.is_rigid
        self.has_solids = bool(self.is_solid.any()) or self.model.materials.changes_phase
        self.pids = np.flatnonzero(self.is_elastic).astype(np.int64)
        self.can_break = bool(len(self.pids)) and bool(
            np.isfinite(self.model.materials.fracture_limit[self.material[self.pids]]).any()
            if self.model.materials.fracture_limit is not None else False)

    def _geometry(self, changed=None):
        """Volumes and gradients of the bond table: all, or what a bond edit of the pids
        ``changed`` reaches (elastic.reference_geometry)."""
        self.correct = self.is_elastic & self.correct_table
        self.kmat = elastic.reference_geometry(
            self.bonds, self.rest_volume, self.h, self.correct,
            kmat=None if changed is None else self.kmat, changed=changed)

    def update_moduli(self, state):
        """E (through lambda and G) of every particle scaled by its stiffness (phase.py)."""
        scale_moduli(state.pid, state.stiff, self.lam_max, self.shear_max, self.lam,
                     self.shear)

    def reclassify(self, state, changed=None):
        """After a phase change: masks from the new phases, gradients of the new bond
        table (around the pids ``changed``: those whose bonds were edited, None for all),
        bodies and rigid bodies recounted; new solids start unstrained."""
        self._set_masks(state.in_output_order("phase"))
        # what is not elastic holds no strain (a particle that freezes later starts
        # unstrained): only the changed particles can hold any
        fresh = ~self.is_elastic
        if changed is not None:
            fresh = np.unique(changed)
            fresh = fresh[~self.is_elastic[fresh]]
        self.eps_p[:, fresh] = 0.0
        self.eps_prev[:, fresh] = 0.0
        self.strain[fresh] = 0.0
        self.piola[fresh] = 0.0
        self._geometry(changed)
        self.recount(state)

    @property
    def n(self):
        return len(self.pids)

    def recount(self, state):
        """Bodies and rigid bodies from the current bonds (after a bond change); rigid
        bodies get mass, inertia and momenta from their particles' current state."""
        b = self.bonds
        self.body = elastic.components(b, self.is_solid)
        state.body_id[:] = self.body[state.pid]
        was_rigid = state.rigid_id >= 0
        labels = elastic.components(b, self.is_rigid & ~self.held)
        if not np.array_equal(labels, self.rigid.body_of_pid):
            # membership changed: rebuild (a merge or split conserves P and L); else
            # the bodies go on as integrated
            paths = []
            for r in range(int(labels.max()) + 1 if labels.size else 0):
                first = int(np.flatnonzero(labels == r)[0])
                paths.append(None if self._paths is None
                             else self._paths[self._object_of_pid[first]])
            self.rigid.rebuild(state, labels, paths)
            self.rigid.prime(state)
        # rigid particles move with their body; particles that left one move on their own
        now_rigid = state.rigid_id >= 0
        state.movable[now_rigid] = False
        state.movable[was_rigid & ~now_rigid & ~self.held[state.pid]] = True
        # rigid particles bonded to an elastic one receive its elastic forces
        self.force_pids = force_receivers(b.offsets, b.nbr, b.active, self.is_rigid,
                                          self.is_elastic)

    def _where(self, state):
        self.where[state.pid] = np.arange(state.n)

    def forces(self, state, dt):
        """Strain, plastic flow and stress, then acc += elastic force / m (in place)."""
        if not self.n:
            return
        self._where(state)
        b = self.bonds
        elastic.strain_stress(state.x, self.where, self.pids, b.offsets, b.nbr, b.x0, b.d,
                              b.active, self.lam, self.shear, self.yield_strain,
                              self.plastic_limit, self.creep, self.damping, dt, self.eps_p,
                              self.eps_prev, self.piola, self.strain, self.energy)
        elastic.elastic_forces(self.where, self.force_pids, b.offsets, b.nbr, b.vd, b.vd_rev,
                               b.active, self.piola, self.mass, state.a)

    def fracture(self, state):
        """Break over-stretched bonds (both directions); on any break recompute volumes,
        gradients and bodies. Returns the number of bonds broken (counting each once)."""
        if not (self.n and self.can_break):
            return 0
        self._where(state)
        b = self.bonds
        elastic.stretched_bonds(state.x, self.where, self.pids, b.offsets, b.nbr, b.x0,
                                b.active, self.fracture_limit, self.broken)
        # stretched_bonds marks the slots of elastic particles; a bond to a rigid particle
        # has its other slot on the rigid side, which must go too (else the bodies stay
        # joined and the elastic force still acts on the rigid side)
        act = np.flatnonzero(b.active)
        self.broken[act] |= self.broken[b.rev[act]]
        k = int(self.broken.sum())
        if k == 0:
            return 0
        b.active &= ~self.broken
        self.broken[:] = False
        self._geometry()
        self.recount(state)
        return k // 2
