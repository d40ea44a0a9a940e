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

from . import elastic
from .rigid import RigidBodies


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

    def __init__(self, model, state):
        mats = model.materials
        n = state.n
        mat = state.in_output_order("material")
        self.h = model.h
        self.mass = np.ascontiguousarray(state.in_output_order("mass"), dtype=np.float64)
        none = np.zeros(n, dtype=bool)
        el = mats.elastic[mat] if mats.elastic is not None else none
        rg = mats.rigid[mat] if mats.rigid is not None else none
        self.is_elastic = el
        self.is_rigid = rg
        self.is_solid = el | rg
        self.has_solids = bool(self.is_solid.any())
        self.pids = np.flatnonzero(el).astype(np.int64)
        obj = state.in_output_order("object_id")
        group = (np.asarray(model.object_group)[obj] if model.object_group is not None
                 else obj)
        key = np.where(self.is_solid, group, -1)
        self.bonds = elastic.bond_table(state.in_output_order("x").T, key, model.h)
        self.correct = np.zeros(n, dtype=bool)
        if len(self.pids):
            self.correct = el & mats.correction[mat]
        self.rest_volume = self.mass / mats.rest_density[mat]
        self.kmat = elastic.reference_geometry(self.bonds, self.rest_volume, model.h,
                                               self.correct)

        def table(name, fill):
            t = getattr(mats, name)
            return np.ascontiguousarray(t[mat] if t is not None else np.full(n, fill),
                                        dtype=np.float64)

        self.lam = table("lame_lambda", 0.0)
        self.shear = table("shear_modulus", 0.0)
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
        self.can_break = bool(np.isfinite(self.fracture_limit[self.pids]).any()) if len(
            self.pids) else False
        self.rigid = RigidBodies(n, model.spacing)
        self._paths = model.object_paths
        self._object_of_pid = obj
        # rigid particles move with their body, not one by one; held (fixed, clamped)
        # rigid particles stay out of the bodies and stay put
        held = ~state.in_output_order("movable")
        self._rigid_free = rg & ~held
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
        labels = elastic.components(b, self._rigid_free)
        paths = []
        for r in range(int(labels.max()) + 1 if labels.size else 0):
            first = int(np.flatnonzero(labels == r)[0])
            paths.append(None if self._paths is None else self._paths[self._object_of_pid[first]])
        self.rigid.rebuild(state, labels, paths)
        self.rigid.prime(state)
        state.movable[:] = np.where(state.rigid_id >= 0, False, state.movable)
        # rigid particles bonded to an elastic one receive its elastic forces
        rows = np.repeat(np.arange(len(b.offsets) - 1), np.diff(b.offsets))
        joined = np.zeros(len(self.is_rigid), dtype=bool)
        link = b.active & self.is_rigid[rows] & self.is_elastic[b.nbr]
        joined[rows[link]] = True
        self.force_pids = np.flatnonzero(self.is_elastic | joined).astype(np.int64)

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
        k = int(self.broken.sum())
        if k == 0:
            return 0
        b.active &= ~self.broken
        self.broken[:] = False
        self.kmat = elastic.reference_geometry(b, self.rest_volume, self.h, self.correct)
        self.recount(state)
        return k // 2
