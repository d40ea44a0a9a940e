"""The elastic forces of a run (Solenthaler 2007 §Elastic Bodies): per-particle moduli,
plastic strain, stress and strain energy of the elastic particles, the forces they give
across the bonds of :class:`sphpipe.sim.solids.bodies.SolidBodies` (whose table and masks they
read), and which bonds are stretched past the fracture limit. The numerics are in
:mod:`sphpipe.sim.solids.elastic`; this class only arranges arrays, in output (pid) order.

Elastic forces act across bonds between a rigid and an elastic particle too (the rigid
particle's stress is zero, so each bond pair stays antisymmetric): such rigid particles
are in ``force_pids``.
"""

import numpy as np
from numba import njit, prange

from . import elastic
from ..effect import Effect
from .implicit_elastic import ElasticEnergy
from ..registry import INDEX, PID, SCRATCH, STATE, TABLE


@njit(cache=True, parallel=True)
def scale_moduli(pid, stiff, lam_max, shear_max, lam, shear):
    """lam, shear (by pid) = the material's values times each particle's stiffness."""
    for i in prange(pid.shape[0]):
        p = pid[i]
        lam[p] = lam_max[p] * stiff[i]
        shear[p] = shear_max[p] * stiff[i]


@njit(cache=True, parallel=True)
def add_accelerations(recv, where, mass, f, acc):
    """acc (by solver index) += f / m (by pid) on the receivers."""
    for e in prange(recv.shape[0]):
        k = recv[e]
        i = where[k]
        for c in range(3):
            acc[c, i] += f[c, k] / mass[k]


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


class ElasticForces(Effect):
    """Elastic strain, stress and forces of one run.

    As an effect (sim/effect.py): its forces in the force stage (unless a strategy
    integrates them implicitly: ``solved``), its moduli after the heat pass, fracture at
    the end of a step, the geometry after any bond edit.

    Attributes (N particles, E of them elastic)
    -------------------------------------------
    pids : (E,) int64, pids of the elastic particles (strain and stress).
    force_pids : (F,) int64, pids that receive elastic forces: the elastic ones and the
        rigid ones bonded to an elastic particle.
    bonds : the bond table of the solids (shared with SolidBodies, edited there).
    eps_p : (6, N) plastic strain; piola : (N, 9) P = F sigma (Pa), row-major per particle;
    strain : (N,) von Mises equivalent strain (-); energy : (N,) strain energy density
    (J/m^3; times bonds.vol gives J).
    solved : bool, a strategy integrates these forces itself (implicit elasticity,
        sim/solids/implicit_elastic.py): the force stage leaves them out once a step is under way.
    broken_total : bonds broken by fracture so far.
    """

    # per-particle arrays (sim/registry.py): moduli and limits by pid, the plastic strain
    # and the damping's last strain carried, stress and energy of the step
    PARTICLE_ARRAYS = {
        **{k: (PID, TABLE) for k in ("mass", "correct_table", "rest_volume", "lam_max",
                                     "shear_max", "lam", "shear", "yield_strain",
                                     "plastic_limit", "creep", "damping", "fracture_limit",
                                     "gamma", "kmat", "correct")},
        "eps_p": (PID, STATE), "eps_prev": (PID, STATE),
        "piola": (PID, SCRATCH), "strain": (PID, SCRATCH), "energy": (PID, SCRATCH),
        "pids": (PID, INDEX), "force_pids": (PID, INDEX),
    }

    name = "elastic"

    def __init__(self, model, state, solids):
        mats = model.materials
        n = state.n
        mat = solids.material
        self.model = model
        self.h = model.h
        self.solids = solids
        self.bonds = solids.bonds
        self.mass = np.ascontiguousarray(state.in_output_order("mass"), dtype=np.float64)
        self.correct_table = (np.zeros(n, dtype=bool) if mats.gradient_correction is None
                              else mats.gradient_correction[mat])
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
        # the zero-energy-mode stiffness gamma (every elastic path's: ElasticEnergy)
        self.gamma = table("zero_energy_control", 0.0)
        self.eps_p = np.zeros((6, n))
        self.eps_prev = np.zeros((6, n))
        self.piola = np.zeros((n, 9))
        self.strain = np.zeros(n)
        self.energy = np.zeros(n)
        self.broken = np.zeros(len(self.bonds.nbr), dtype=np.bool_)
        self.kmat = None  # correction matrices, made by the first (full) refresh
        self.version = 0  # counts refreshes (implicit_elastic.py follows the geometry)
        self.solved = False
        self.broken_total = 0
        self.changes_phase = bool(mats.changes_phase)
        self.update_moduli(state)
        self.refresh()
        # explicit elasticity with a material's zero_energy_control: the stress and the
        # zero-energy term together (implicit_elastic.ElasticEnergy); without the term a bar
        # a few particles thick bends 1.7 times too far (tests/test_elastic_bending.py)
        self.zero_energy = None
        if model.elasticity == "explicit" and np.any(self.gamma[mats.can_be_elastic[mat]] > 0.0):
            self.zero_energy = ElasticEnergy(self, self.gamma, damped=True)

    @property
    def n(self):
        return len(self.pids)

    def update_moduli(self, state):
        """E (through lambda and G) of every particle scaled by its stiffness (phase.py)."""
        scale_moduli(state.pid, state.stiff, self.lam_max, self.shear_max, self.lam,
                     self.shear)

    def refresh(self, changed=None):
        """After the solids' masks or bonds changed (a phase change, a fracture): the
        elastic pids, the reference geometry of the bond table (all, or what a bond edit
        of the pids ``changed`` reaches: elastic.reference_geometry), the force
        receivers; what is no longer elastic holds no strain (a particle that freezes
        later starts unstrained)."""
        sv = self.solids
        self.pids = np.flatnonzero(sv.is_elastic).astype(np.int64)
        fresh = ~sv.is_elastic
        if changed is not None:
            fresh = np.unique(changed)
            fresh = fresh[~sv.is_elastic[fresh]]
        self.eps_p[:, fresh] = 0.0
        self.eps_prev[:, fresh] = 0.0
        self.strain[fresh] = 0.0
        self.piola[fresh] = 0.0
        fl = self.model.materials.fracture_limit
        self.can_break = bool(len(self.pids)) and bool(
            np.isfinite(fl[sv.material[self.pids]]).any() if fl is not None else False)
        self.correct = sv.is_elastic & self.correct_table
        self.kmat = elastic.reference_geometry(
            self.bonds, self.rest_volume, self.h, self.correct,
            kmat=None if changed is None else self.kmat,
            changed=changed)
        b = self.bonds
        self.force_pids = force_receivers(b.offsets, b.nbr, b.active, sv.is_rigid,
                                          sv.is_elastic)
        self.version += 1

    # -- the effect's hooks (sim/effect.py) -------------------------------------------
    def forces(self, ctx, acc):
        """acc += the elastic forces / m (explicit), unless a strategy solves them."""
        if self.solved and ctx.dt > 0.0:
            return
        self.add_forces(ctx.state, ctx.dt, acc)

    def update(self, ctx):
        """E (through lambda and G) follows each particle's stiffness after a heat pass."""
        if self.changes_phase and ctx.heated:
            self.update_moduli(ctx.state)

    def after_step(self, ctx):
        """Fracture: over-stretched bonds break (the bodies and geometry then follow)."""
        k = self.break_stretched(ctx.state)
        if k:
            self.broken_total += k
            return True
        return None

    def on_bonds_changed(self, ctx, edited):
        self.refresh(edited)

    # -- the numerics' arrangement ----------------------------------------------------
    def add_forces(self, state, dt, acc=None):
        """Strain, plastic flow and stress, then acc (state.a) += elastic force / m."""
        if not self.n:
            return
        acc = state.a if acc is None else acc
        b, where = self.bonds, self.solids.where
        if self.zero_energy is not None:
            self.zero_energy.prepare(state, dt)
            add_accelerations(self.force_pids, where, self.mass, self.zero_energy.f, acc)
            return
        elastic.strain_stress(state.x, where, self.pids, b.offsets, b.nbr, b.x0, b.d,
                              b.active, self.lam, self.shear, self.yield_strain,
                              self.plastic_limit, self.creep, self.damping, dt, self.eps_p,
                              self.eps_prev, self.piola, self.strain, self.energy)
        elastic.elastic_forces(where, self.force_pids, b.offsets, b.nbr, b.vd, b.vd_rev,
                               b.active, self.piola, self.mass, acc)

    def break_stretched(self, state):
        """Remove the bonds stretched past the fracture limit (both slots); returns the
        number of bonds broken (each counted once). The caller refreshes and recounts."""
        if not (self.n and self.can_break):
            return 0
        b = self.bonds
        elastic.stretched_bonds(state.x, self.solids.where, self.pids, b.offsets, b.nbr,
                                b.x0, b.active, self.fracture_limit, self.broken)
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
        return k // 2
