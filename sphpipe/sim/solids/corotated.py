"""Corotated elastic solids at the liquid's step: Kugelstadt, Bender, Fernandez-Fernandez,
Jeske, Loeschner, Longva 2021, "Fast Corotated Elastic SPH Solids with Implicit
Zero-Energy Mode Control" (Proc. ACM Comput. Graph. Interact. Tech. 4(3)).

The energy per elastic particle is the corotated one, psi = G |F - R|^2 + lam/2 (tr(R^T F)
- 3)^2 (R the rotation of F's polar decomposition; the same E and nu as the Saint-Venant-
Kirchhoff energy of sim/solids/elastic.py at small strain), plus the zero-energy-mode term
U_z of implicit_elastic.py (the materials' ``zero_energy_control``). Per step, after the
other non-pressure forces (state.a, the step's known load):

1. the prediction v* = v + dt a, x~ = x + dt v*, and the rotations R_i of F_i(x~)
   (Newton's method on the rotation, warm-started from the last step's quaternion);
2. backward Euler over the free particles, linearised at x~: (M + dt D + dt^2 (K_s - K_r
   + K_lam + K_c)) dv = dt f(x~) - dt D v*, with K_s the Hessian of the stretch and
   zero-energy terms with R held (one N x N matrix for x, y and z, constant while the
   bonds and moduli are: the paper's operator splitting), K_r the share of R's own turn
   in the stretch term's Hessian (corotated_increment: without it local turns, a bending
   bar's, are resisted as stretches), K_lam the volume term's, K_c the contact stiffness
   of the elastic particles (implicit_contact.py), D the Kelvin-Voigt damping (the
   pattern of K_s - K_r: turns are not damped).

The paper solves the stretch part with a sparse Cholesky factor of M + dt^2 K_s made once
(one substitution a step) and the volume part after it by unpreconditioned conjugate
gradients, whose iterations grow with sqrt(E) dt / h. Here the factor (stretch_system.py,
with D, R held) preconditions conjugate gradients on the whole system instead: A <= (1 + 3
lam / (2 G)) (M + dt D + dt^2 K_s) away from contact, and A is below the factor's matrix
only in the local turns, so the iterations stay bounded whatever E and dt (measured in
docs/physics.md), one substitution each. A
factor made for another step, other moduli or bonds (a melt in progress) still
preconditions the current system; the bodies that changed are refactored when a solve
takes more than ``refactor_iterations`` and the iterations since the last
factorisation are worth one (``FACTOR_WORTH``, counted so that runs repeat bit for
bit). Soft bodies (``FACTOR_STIFFNESS``) and large ones (``FACTOR_PARTICLES``) take
Jacobi instead.

The step's elastic force handed to the integrator is f(x~) - dt D v* plus the system's
increments at the solved dv: antisymmetric pair terms (momentum is exact whatever the
solve's residual), which gives v* + dv on the free rows. Held, clamped and rigid particles
bonded to a body are Dirichlet rows that move with their own velocity and take the
reaction. Plasticity is not modelled on this path (the scene loader refuses it).
"""

import numpy as np
from numba import njit, prange

from ..linalg import sym3_adjugate
from .corotated_stress import (corotated_increment, corotated_stress, rotation_sensitivity,
                               rotations, strain_energy)
from .implicit_elastic import (ImplicitElasticity, deformation, effective_forces,
                               free_rows, jacobi_diagonal, pair_forces, system_apply,
                               zero_energy_coefficients)
from .bonds import components
from .rigid_rows import (rigid_frames, rigid_load, rigid_predict, rigid_project,
                         rigid_rows_apply)
from .stretch_system import Factor, assemble
from ..registry import INDEX, PID, SCRATCH, SOLVER, STATE, TABLE


# ------------------------------------------------------------------------- kernels

@njit(cache=True, parallel=True)
def predict(recv, where, free, x, v, a, dt, vstar, xt):
    """v* = v + dt a on the free rows (v on the others), x~ = x + dt v*, by pid."""
    for e in prange(recv.shape[0]):
        k = recv[e]
        i = where[k]
        for c in range(3):
            w = v[c, i] + dt * a[c, i] if free[k] else v[c, i]
            vstar[c, k] = w
            xt[c, k] = x[c, i] + dt * w


@njit(cache=True)
def remove_torque(recv, where, body_id, anchored, x, mass, f, kf, dt, sums, acc):
    """acc -= alpha_b x (x - c_b) per body b of the receivers, alpha_b = I_b^-1 tau_b, tau_b
    the torque of the elastic forces f + kf / dt about the body's centre of mass c_b at
    the step's start, I_b its inertia tensor there. The forces are those of the
    corotated energy at the predicted positions x~ = x + dt v*, where their torque
    vanishes (P F^T is symmetric), and of its increments with R held; about x they
    exert a torque of order dt^2 |v| |f| that no internal force may (it took 1.2% of a
    spinning cube's angular momentum in 500 steps). The correction is a rigid
    rotation's field: it changes no momentum and leaves every body's angular momentum
    to the external forces alone (a rigid body bonded to the body and in the solve
    takes its share through its bonded particles). A body with ``anchored`` particles
    (held: clamped, fixed; or on a path) is left as it is: the anchor takes any torque,
    and a rotation field on the particles that do move would be one more."""
    nb = 0
    for e in range(recv.shape[0]):
        nb = max(nb, body_id[where[recv[e]]] + 1)
    for b in range(nb):
        for k in range(16):
            sums[b, k] = 0.0
    for e in range(recv.shape[0]):
        k = recv[e]
        i = where[k]
        b = body_id[i]
        m = mass[k]
        if anchored[k]:
            sums[b, 7] = -1.0  # marks the body: no correction
        sums[b, 0] += m
        for c in range(3):
            sums[b, 1 + c] += m * x[c, i]
    for e in range(recv.shape[0]):
        k = recv[e]
        i = where[k]
        b = body_id[i]
        m = mass[k]
        if sums[b, 7] < 0.0:
            continue
        r0 = x[0, i] - sums[b, 1] / sums[b, 0]
        r1 = x[1, i] - sums[b, 2] / sums[b, 0]
        r2 = x[2, i] - sums[b, 3] / sums[b, 0]
        f0 = f[0, k] + kf[0, k] / dt
        f1 = f[1, k] + kf[1, k] / dt
        f2 = f[2, k] + kf[2, k] / dt
        sums[b, 4] += r1 * f2 - r2 * f1
        sums[b, 5] += r2 * f0 - r0 * f2
        sums[b, 6] += r0 * f1 - r1 * f0
        rr = r0 * r0 + r1 * r1 + r2 * r2
        sums[b, 7] += m * (rr - r0 * r0)
        sums[b, 8] += m * (rr - r1 * r1)
        sums[b, 9] += m * (rr - r2 * r2)
        sums[b, 10] -= m * r0 * r1
        sums[b, 11] -= m * r0 * r2
        sums[b, 12] -= m * r1 * r2
    for b in range(nb):
        i00, i11, i22 = sums[b, 7], sums[b, 8], sums[b, 9]
        i01, i02, i12 = sums[b, 10], sums[b, 11], sums[b, 12]
        a00, a01, a02, a11, a12, a22, det = sym3_adjugate(i00, i01, i02, i11, i12, i22)
        t0, t1, t2 = sums[b, 4], sums[b, 5], sums[b, 6]
        if i00 >= 0.0 and det > 1e-30 * (i00 + i11 + i22) ** 3:
            sums[b, 13] = (a00 * t0 + a01 * t1 + a02 * t2) / det
            sums[b, 14] = (a01 * t0 + a11 * t1 + a12 * t2) / det
            sums[b, 15] = (a02 * t0 + a12 * t1 + a22 * t2) / det
        else:  # a single particle or a line: no torque to speak of
            sums[b, 13] = sums[b, 14] = sums[b, 15] = 0.0
    for e in range(recv.shape[0]):
        k = recv[e]
        i = where[k]
        b = body_id[i]
        r0 = x[0, i] - sums[b, 1] / sums[b, 0]
        r1 = x[1, i] - sums[b, 2] / sums[b, 0]
        r2 = x[2, i] - sums[b, 3] / sums[b, 0]
        w0, w1, w2 = sums[b, 13], sums[b, 14], sums[b, 15]
        acc[0, i] -= w1 * r2 - w2 * r1
        acc[1, i] -= w2 * r0 - w0 * r2
        acc[2, i] -= w0 * r1 - w1 * r0


@njit(cache=True, parallel=True)
def keep_free(recv, free, covered, inv_diag, r, z):
    """z = 0 off the free rows, inv_diag r on free rows not ``covered`` by a factor."""
    for e in prange(recv.shape[0]):
        k = recv[e]
        if not free[k]:
            z[0, k] = 0.0
            z[1, k] = 0.0
            z[2, k] = 0.0
        elif not covered[k]:
            for c in range(3):
                z[c, k] = inv_diag[k] * r[c, k]


# -------------------------------------------------------------------------- solver

class CorotatedElasticity(ImplicitElasticity):
    """The corotated elastic step of one run (see the module) over its ElasticForces, in
    pid order; a strategy beside ImplicitElasticity (``step(state, dt, contact)``, the
    same seam in solvers/dfsph.py).

    ``iterations``: the last solve's; ``factors``: one stretch_system.Factor per elastic
    body; ``factorisations`` and ``factor_seconds``: made so far and the time they took
    (s); ``refactor``: the bodies whose stamp moved on are refactored at the next step.
    """

    # per-particle arrays (sim/registry.py), by pid: quat warm-starts the rotations
    PARTICLE_ARRAYS = {
        "quat": (PID, STATE), "rows": (PID, INDEX), "rigid_rows": (PID, INDEX),
        **{k: (PID, TABLE) for k in ("no_coef", "covered", "anchored")},
        **{k: (PID, SCRATCH) for k in ("xt", "vstar", "R", "B", "P", "dF_contact",
                                       "body_sums", "modulus", "rigid_lab", "momenta")},
        "_x": (SOLVER, SCRATCH),  # the step's state.x, by solver index
    }

    # bodies whose largest diagonal of dt^2 K + dt D is below this many times the mass
    # go without a factor (Jacobi): soft ones, whose system is near M
    FACTOR_STIFFNESS = 30.0
    # and bodies of more particles than this: a substitution costs more than the
    # iterations it saves (docs/physics.md, Corotated elasticity, gives the measurements)
    FACTOR_PARTICLES = 3000
    # a factorisation of the stiff bodies costs about this many CG iterations per free
    # elastic particle (benchmarks/bench_stretch_factor.py: 0.037 at 1,000 particles,
    # 0.024 at 2,744, the sizes that are factored)
    FACTOR_WORTH = 0.03
    # Newton iterations of the rotations per step, warm-started from the last step's:
    # quadratic, two reach round-off for a turn of 0.05 rad (tests/test_corotated.py)
    ROTATION_ITERATIONS = 2

    def __init__(self, forces, zero_energy, tolerance=1e-3, max_iterations=200,
                 refactor_iterations=8):
        super().__init__(forces, zero_energy, tolerance, max_iterations)
        n = len(forces.mass)
        z3 = lambda: np.zeros((3, n))  # noqa: E731
        self.xt, self.vstar = z3(), z3()
        self.quat = np.zeros((n, 4))
        self.quat[:, 0] = 1.0
        self.R = np.zeros((n, 9))
        self.B = np.zeros((n, 9))  # rotation_sensitivity's, per pid
        self.P = np.zeros((n, 9))
        self.no_coef = np.zeros(n)
        self.dF_contact = np.zeros((3, n))
        self.body_sums = np.zeros((n, 16))  # remove_torque's, per body
        self.modulus = np.zeros(n)  # G + eta / dt: the system's shear modulus
        self.covered = np.zeros(n, dtype=np.bool_)  # free pids that a factor holds
        self.refactor_iterations = int(refactor_iterations)
        self.factors = []
        self.refactor = True
        self.factorisations = 0
        self.factor_seconds = 0.0
        self.since_factor = 0  # CG iterations since the last factorisation
        # rigid bodies bonded to the elastic ones, in the solve (rigid_frames)
        self.rigid_rows = np.zeros(0, dtype=np.int64)  # their particles' pids
        self.rigid_lab = np.full(n, -1, dtype=np.int64)  # per pid: their body's index
        self.rigid_sums = np.zeros((0, 16))
        self.rigid_acc = np.zeros((0, 6))
        self.momenta = z3()
        self.anchored = np.zeros(n, dtype=np.bool_)  # remove_torque's
        self.rows = np.zeros(0, dtype=np.int64)  # the solve's rows: receivers and those
        self.elastic_count = 0  # free elastic particles at the last factorisation

    # -- the stretch system's factors ------------------------------------------------
    def _stamp(self, pids, dt):
        """What a body's A depends on: the step, its moduli and its bonds (their count
        and gradients)."""
        b = self.el.bonds
        slots = _slots(b, pids)
        return (dt, float(np.sum(self.modulus[pids] * b.vol[pids])),
                float(np.sum(self.coef[pids])), len(slots), float(np.abs(b.d[:, slots]).sum()))

    def _factorise(self, dt):
        """A factor per elastic body (components of the free elastic particles over their
        bonds), keeping those whose particles and stamp have not changed."""
        el, b = self.el, self.el.bonds
        labels = components(b, self.free & el.solids.is_elastic)
        self.elastic_count = int(np.count_nonzero(self.free & el.solids.is_elastic))
        old = {(f.pids.tobytes(), f.stamp): f for f in self.factors}
        fresh = []
        count = int(labels.max()) + 1 if labels.size else 0
        order = np.argsort(labels, kind="stable")
        cuts = np.searchsorted(labels[order], np.arange(count + 1))
        for r in range(count):
            pids = np.ascontiguousarray(order[cuts[r]:cuts[r + 1]], dtype=np.int64)
            # a soft body's system is near M: Jacobi needs few iterations, and each of
            # them costs a fraction of a substitution (docs/physics.md)
            stiffness = float(np.max(1.0 / (self.inv_diag[pids] * el.mass[pids]))) - 1.0
            if stiffness < self.FACTOR_STIFFNESS or len(pids) > self.FACTOR_PARTICLES:
                continue
            stamp = self._stamp(pids, dt)
            f = old.get((pids.tobytes(), stamp))
            if f is None:
                # the elastic particles whose F sees a free one: the body's and its
                # held or clamped elastic partners
                ks = np.unique(np.concatenate([pids, b.nbr[_slots(b, pids)]]))
                ks = np.ascontiguousarray(ks[el.solids.is_elastic[ks]])
                a = assemble(ks, pids, b, self.modulus, self.coef, self.wgt, el.mass, dt)
                f = Factor(pids, a, dt, stamp)
                self.factorisations += 1
                self.factor_seconds += f.seconds
            fresh.append(f)
        self.factors = fresh
        self.covered[:] = False
        for f in fresh:
            self.covered[f.pids] = True
        self.refactor = False
        self.since_factor = 0

    def _precondition(self, r, z):
        """z = A_f^-1 r per body (the factors), Jacobi on free rows no factor holds (a
        particle frozen since), 0 off the free rows."""
        recv = self.el.force_pids
        z[:, recv] = 0.0
        for f in self.factors:
            f.solve(r, z)
        keep_free(recv, self.free, self.covered, self.inv_diag, r, z)
        if len(self.rigid_rows):  # the rigid bodies: their mass and inertia
            rigid_project(self.rigid_rows, self.el.solids.where, self._x, self.rigid_lab,
                          self.rigid_sums, self.el.mass, r, False, self.rigid_acc, z)

    def _apply(self, w, out):
        """out = (M + dt D + dt^2 K) w on the solve's rows (the CG operator), the rigid
        rows' as their representative; self.kw = Kf(w)."""
        self.force_increment(w, self.dt, self.kw)
        system_apply(self.el.force_pids, self.free, self.el.mass, w, self.kw, out)
        if len(self.rigid_rows):
            rr = self.rigid_rows
            rigid_rows_apply(rr, self.el.mass, w, self.kw, out)
            rigid_project(rr, self.el.solids.where, self._x, self.rigid_lab, self.rigid_sums,
                          self.el.mass, out, True, self.rigid_acc, out)

    def _rigid_bodies(self, state, bodies, recv):
        """The rows of the free rigid bodies (``bodies``: per pid, the index of a particle's
        rigid body that is neither driven nor fixed, -1 for none) that have receivers:
        each joins the solve with its mass and inertia (rigid_frames)."""
        self.rigid_lab[self.rigid_rows] = -1
        if bodies is None:
            self.rigid_rows = np.zeros(0, dtype=np.int64)
            return
        rec = bodies[recv]
        touched = np.unique(rec[rec >= 0])
        if not len(touched):
            self.rigid_rows = np.zeros(0, dtype=np.int64)
            return
        rows = np.flatnonzero(np.isin(bodies, touched)).astype(np.int64)
        self.rigid_rows = rows
        self.rigid_lab[rows] = np.searchsorted(touched, bodies[rows])
        self.rigid_sums = np.zeros((len(touched), 16))
        self.rigid_acc = np.zeros((len(touched), 6))
        rigid_frames(rows, self.el.solids.where, state.x, self.el.mass, self.rigid_lab,
                     self.rigid_sums)
        # the rows off the receivers carry no force of their own
        extra = rows[~np.isin(rows, recv)]
        for a in (self.f, self.kv, self.kw, self.dF_contact):
            a[:, extra] = 0.0

    # -- the step --------------------------------------------------------------------
    def step(self, state, dt, contact=None, rigid_bodies=None):
        """acc += the step's elastic force / m (see the module); ``rigid_bodies``: per
        pid, the index of the free rigid body a particle belongs to (-1 none), the bodies
        that join the solve where they are bonded to elastic ones."""
        self.contact = contact
        self._x = state.x
        el = self.el
        if not el.n:
            return
        if self.version != el.version:
            self._geometry()  # the factors stay: preconditioners until refactored
        b, where, recv, pids = el.bonds, el.solids.where, el.force_pids, el.pids
        free_rows(recv, where, el.solids.is_elastic, state.movable, state.waiting, self.free)
        zero_energy_coefficients(self.gamma, el.lam, el.shear, b.vol, self.fitted,
                                 el.solids.is_elastic, self.coef)
        np.divide(el.damping, dt, out=self.modulus)
        self.modulus += el.shear
        # the prediction x~ = x + dt (v + dt a) and the rotations of F(x~)
        predict(recv, where, self.free, state.x, state.v, state.a, dt, self.vstar, self.xt)
        self._rigid_bodies(state, rigid_bodies, recv)
        rows = recv
        if len(self.rigid_rows):  # the bonded rigid bodies' motion under the known forces
            rigid_predict(self.rigid_rows, where, state.x, state.v, state.a, dt,
                          self.rigid_lab, self.rigid_sums, el.mass, self.rigid_acc,
                          self.momenta, self.vstar, self.xt)
            rows = np.union1d(recv, self.rigid_rows)
        self.rows = rows
        deformation(self.xt, self.ident, pids, b.offsets, b.nbr, b.x0, b.d, b.active, True,
                    self.F)
        rotations(pids, self.F, self.quat, self.ROTATION_ITERATIONS, self.R)
        rotation_sensitivity(pids, self.F, self.R, self.B)
        # the strain energy's forces there (corotated stress, zero-energy term)
        corotated_stress(pids, self.F, self.R, el.shear, el.lam, self.P)
        strain_energy(pids, self.F, self.R, el.shear, el.lam, el.strain, el.energy)
        pair_forces(self.xt, self.ident, recv, b.offsets, b.nbr, b.rev, b.x0, b.active, b.vd,
                    b.vd_rev, self.P, self.F, b.vol, self.wgt, self.ak, self.coef, 1.0, False,
                    self.rot, self.ep, self.f)
        # the damping's load -dt D v* (its change over the step is in the system)
        deformation(self.vstar, self.ident, pids, b.offsets, b.nbr, self.zero_x0, b.d,
                    b.active, False, self.dF)
        corotated_increment(pids, self.dF, self.R, self.B, el.damping, self.no_coef, dt, self.dP)
        pair_forces(self.vstar, self.ident, recv, b.offsets, b.nbr, b.rev, b.x0, b.active,
                    b.vd, b.vd_rev, self.dP, self.dF, b.vol, self.wgt, self.ak, self.no_coef,
                    0.0, False, self.rot, self.ep, self.kv)
        # the contact's stiffness acts on the whole step's motion: -dt^2 K_c v* too
        if self.contact is not None:
            self.contact.increment(self.vstar, dt * dt, self.kv)
        # A dv = dt f(x~) - dt D v* - dt^2 K_c v*, preconditioned by the stretch factors
        jacobi_diagonal(recv, self.free, self.gd, self.gw, el.lam, el.shear, el.damping,
                        self.coef, el.mass, dt * dt, dt, self.inv_diag)
        if self.refactor:
            self._factorise(dt)
        cg = self.cg
        self.dv[:, rows] = 0.0
        _load(recv, self.free, self.f, self.kv, dt, cg.r)
        if len(self.rigid_rows):
            rr = self.rigid_rows
            rigid_load(rr, self.f, self.kv, dt, cg.r)
            rigid_project(rr, where, state.x, self.rigid_lab, self.rigid_sums, el.mass, cg.r,
                          True, self.rigid_acc, cg.r)
        self.rhs[:, rows] = cg.r[:, rows]
        self.dt = dt
        cg.solve(self._apply, rows, self._precondition, self.rhs, self.dv,
                 ((self.kw, self.kv),))
        self.since_factor += cg.iterations
        self.iterations = cg.iterations
        self.residual = cg.residual
        # the bodies whose stamps moved on are refactored at the next step once the solves
        # take more than refactor_iterations and the iterations since the last
        # factorisation are worth one (FACTOR_WORTH: counted, not timed, so that a run
        # repeats itself bit for bit on any machine)
        if (cg.iterations > self.refactor_iterations
                and self.since_factor > self.FACTOR_WORTH * self.elastic_count):
            self.refactor = True
        # the step's force f(x~) + kv / dt (kv = -dt D v* - dt^2 K_c v* - (dt^2 K + dt D)
        # dv), less the
        # torque the forces at x~ exert about x (see remove_torque)
        self.kw[:, recv] = self.kv[:, recv]
        if self.contact is not None:  # the contact's increments are no internal force
            self.dF_contact[:, recv] = 0.0
            self.contact.increment(self.vstar, dt * dt, self.dF_contact)
            self.contact.increment(self.dv, dt * dt, self.dF_contact)
            self.kw[:, recv] -= self.dF_contact[:, recv]
        effective_forces(recv, where, el.mass, self.f, self.kv, dt, state.a)
        # anchored: the receivers neither free nor of a rigid body in the solve
        np.logical_not(self.free, out=self.anchored)
        self.anchored[self.rigid_rows] = False
        remove_torque(recv, where, state.body_id, self.anchored, state.x, el.mass, self.f,
                      self.kw, dt, self.body_sums, state.a)

    def force_increment(self, w, dt, out):
        """out = -(dt^2 K + dt D) w: the elastic and contact forces' change under the
        velocity field w over dt (K the corotated Hessian with R's turn, the zero-energy
        term and the contact, D the Kelvin-Voigt damping)."""
        el, b = self.el, self.el.bonds
        a = dt * dt
        deformation(w, self.ident, el.pids, b.offsets, b.nbr, self.zero_x0, b.d, b.active,
                    False, self.dF)
        corotated_increment(el.pids, self.dF, self.R, self.B, self.modulus, el.lam, a,
                            self.dP)
        pair_forces(w, self.ident, el.force_pids, b.offsets, b.nbr, b.rev, b.x0, b.active,
                    b.vd, b.vd_rev, self.dP, self.dF, b.vol, self.wgt, self.ak, self.coef, a,
                    False, self.rot, self.ep, out)
        if self.contact is not None:
            self.contact.increment(w, a, out)


@njit(cache=True, parallel=True)
def _load(recv, free, f, kf, dt, r):
    """r = dt f + kf on the free rows, 0 on the others."""
    for e in prange(recv.shape[0]):
        k = recv[e]
        for c in range(3):
            r[c, k] = dt * f[c, k] + kf[c, k] if free[k] else 0.0


def _slots(bonds, pids):
    """The active bond slots of the particles ``pids``."""
    b = bonds
    starts, ends = b.offsets[pids], b.offsets[pids + 1]
    idx = np.concatenate([np.arange(s, e) for s, e in zip(starts, ends)]) if len(pids) else \
        np.zeros(0, dtype=np.int64)
    return idx[b.active[idx]]
