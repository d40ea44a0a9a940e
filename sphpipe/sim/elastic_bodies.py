"""The elastic bodies of a run: bond table, per-particle elastic state, and the calls the
time step makes (forces, fracture). The numerics are in :mod:`sphpipe.sim.elastic`;
this class only arranges arrays, all kept in output (pid) order so that the bond table
never has to follow the cell sort: ``where`` maps a pid to its current solver index.
"""

import numpy as np

from . import elastic


class ElasticBodies:
    """Everything elastic of one run.

    Attributes (N particles, E of them elastic, B bonds)
    ----------------------------------------------------
    pids : (E,) int64, pids of the elastic particles.
    bonds : elastic.Bonds.
    eps_p : (6, N) plastic strain; piola : (N, 9) P = F sigma (Pa), row-major per particle;
    strain : (N,) von Mises equivalent strain (-); energy : (N,) strain energy density
    (J/m^3; times bonds.vol gives J).
    body : (N,) int32 body id per pid (-1 for non-elastic particles).
    """

    def __init__(self, model, state):
        mats = model.materials
        n = state.n
        mat = state.in_output_order("material")
        self.h = model.h
        self.mass = np.ascontiguousarray(state.in_output_order("mass"), dtype=np.float64)
        el = (mats.elastic[mat] if mats.elastic is not None else np.zeros(n, dtype=bool))
        self.is_elastic = el
        self.pids = np.flatnonzero(el).astype(np.int64)
        key = np.where(el, state.in_output_order("object_id"), -1)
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
        self.body = elastic.components(self.bonds, el)
        state.body_id[:] = self.body[state.pid]

    @property
    def n(self):
        return len(self.pids)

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
        elastic.elastic_forces(self.where, self.pids, b.offsets, b.nbr, b.vd, b.vd_rev,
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
        self.body = elastic.components(b, self.is_elastic)
        state.body_id[:] = self.body[state.pid]
        return k // 2
