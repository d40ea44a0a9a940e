"""Rigid bodies: Solenthaler et al. 2007 §Rigid Bodies, integrated after Baraff 1997.

The SPH forces on a body's particles (pressure and viscosity against fluid, walls and
other bodies, elastic forces across a rigid-elastic join, gravity; all already summed
into each particle's acceleration a_i by the force pass) become one force and one torque

    F = sum_i m_i a_i,        tau = sum_i (x_i - x_cm) x m_i a_i,

which kick the body's linear momentum P and angular momentum L. The body then moves as a
whole: x_cm += P / M dt, the orientation q (a unit quaternion) turns by omega dt with
omega = I^-1 L, I = R I_body R^T, and every particle is placed at x_cm + R r_i with
velocity P / M + omega x (x_i - x_cm). Pair forces inside one body are never computed
(fluid.forces masks pairs of one body_id), so the particles' relative positions are
exact: a body's pairwise distances change only by round-off.

The step is the same kick-drift-kick leap-frog as the particles' (integrate.py): half a
kick with the last forces, the drift, the new forces, the second half kick. The rotation
uses the midpoint angular velocity (omega at the half-turned orientation), second order
also for bodies whose inertia tensor is not isotropic.

Membership is a per-particle body index (State.rigid_id) built from connected components
over rigid-rigid bonds, so phase change can merge and split bodies by recomputing it:
:meth:`RigidBodies.rebuild` recomputes mass, centre of mass, inertia, P and L from the
particles' current positions and velocities, which conserves momentum through the change.

Kinematic bodies (an object with a ``path``) follow their keyframed displacement; forces
on them are ignored: they push fluid and bodies and are not pushed.
"""

import numpy as np
from numba import njit

from ..effect import Effect
from ..registry import PID, TABLE


# ---------------------------------------------------------------------------- numerics

@njit(cache=True, inline="always")
def _rotation(q0, q1, q2, q3):
    """Row-major rotation matrix of the unit quaternion (w, x, y, z), as nine scalars."""
    return (1.0 - 2.0 * (q2 * q2 + q3 * q3), 2.0 * (q1 * q2 - q0 * q3), 2.0 * (q1 * q3 + q0 * q2),
            2.0 * (q1 * q2 + q0 * q3), 1.0 - 2.0 * (q1 * q1 + q3 * q3), 2.0 * (q2 * q3 - q0 * q1),
            2.0 * (q1 * q3 - q0 * q2), 2.0 * (q2 * q3 + q0 * q1), 1.0 - 2.0 * (q1 * q1 + q2 * q2))


@njit(cache=True)
def _omega(q, inv_ib, ang, b):
    """omega = R I_body^-1 R^T L of body b at orientation q (4,)."""
    r = _rotation(q[0], q[1], q[2], q[3])
    # l_body = R^T L
    lb0 = r[0] * ang[0, b] + r[3] * ang[1, b] + r[6] * ang[2, b]
    lb1 = r[1] * ang[0, b] + r[4] * ang[1, b] + r[7] * ang[2, b]
    lb2 = r[2] * ang[0, b] + r[5] * ang[1, b] + r[8] * ang[2, b]
    wb0 = inv_ib[0, 0, b] * lb0 + inv_ib[0, 1, b] * lb1 + inv_ib[0, 2, b] * lb2
    wb1 = inv_ib[1, 0, b] * lb0 + inv_ib[1, 1, b] * lb1 + inv_ib[1, 2, b] * lb2
    wb2 = inv_ib[2, 0, b] * lb0 + inv_ib[2, 1, b] * lb1 + inv_ib[2, 2, b] * lb2
    return (r[0] * wb0 + r[1] * wb1 + r[2] * wb2,
            r[3] * wb0 + r[4] * wb1 + r[5] * wb2,
            r[6] * wb0 + r[7] * wb1 + r[8] * wb2)


@njit(cache=True)
def _turn(q, w0, w1, w2, t, out):
    """out = exp(omega t / 2) * q: q turned by the angle |omega| t about omega (world)."""
    wn = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    ang = wn * t
    if wn > 0.0:
        s = np.sin(0.5 * ang) / wn
        c = np.cos(0.5 * ang)
    else:
        s = 0.5 * t
        c = 1.0
    d0, d1, d2, d3 = c, s * w0, s * w1, s * w2
    a0, a1, a2, a3 = q[0], q[1], q[2], q[3]
    o0 = d0 * a0 - d1 * a1 - d2 * a2 - d3 * a3
    o1 = d0 * a1 + d1 * a0 + d2 * a3 - d3 * a2
    o2 = d0 * a2 - d1 * a3 + d2 * a0 + d3 * a1
    o3 = d0 * a3 + d1 * a2 - d2 * a1 + d3 * a0
    n = np.sqrt(o0 * o0 + o1 * o1 + o2 * o2 + o3 * o3)  # keep it a unit quaternion
    out[0], out[1], out[2], out[3] = o0 / n, o1 / n, o2 / n, o3 / n


@njit(cache=True)
def drift_bodies(mass, com, quat, mom, ang, inv_ib, force, torque, driven, dt, omega):
    """First half of the body step: P, L += (F, tau) dt/2; x_cm += P/M dt; q turned by the
    midpoint omega. Driven bodies are skipped (their motion is set by their path).
    omega : (3, B) output, angular velocity at the new orientation (rad/s)."""
    qh = np.empty(4)
    qn = np.empty(4)
    for b in range(mass.shape[0]):
        if driven[b]:
            continue
        for k in range(3):
            mom[k, b] += 0.5 * dt * force[k, b]
            ang[k, b] += 0.5 * dt * torque[k, b]
            com[k, b] += dt * mom[k, b] / mass[b]
        q = quat[:, b]
        w0, w1, w2 = _omega(q, inv_ib, ang, b)
        _turn(q, w0, w1, w2, 0.5 * dt, qh)
        w0, w1, w2 = _omega(qh, inv_ib, ang, b)
        _turn(q, w0, w1, w2, dt, qn)
        for k in range(4):
            quat[k, b] = qn[k]
        w0, w1, w2 = _omega(qn, inv_ib, ang, b)
        omega[0, b], omega[1, b], omega[2, b] = w0, w1, w2


@njit(cache=True)
def place_particles(x, v, rigid_id, pid, r_body, mass, com, quat, mom, omega):
    """x_i = x_cm + R r_i, v_i = P/M + omega x (x_i - x_cm) for every rigid particle
    (arrays in solver order; r_body by pid)."""
    for i in range(x.shape[1]):
        b = rigid_id[i]
        if b < 0:
            continue
        p = pid[i]
        r = _rotation(quat[0, b], quat[1, b], quat[2, b], quat[3, b])
        d0 = r[0] * r_body[0, p] + r[1] * r_body[1, p] + r[2] * r_body[2, p]
        d1 = r[3] * r_body[0, p] + r[4] * r_body[1, p] + r[5] * r_body[2, p]
        d2 = r[6] * r_body[0, p] + r[7] * r_body[1, p] + r[8] * r_body[2, p]
        x[0, i] = com[0, b] + d0
        x[1, i] = com[1, b] + d1
        x[2, i] = com[2, b] + d2
        w0, w1, w2 = omega[0, b], omega[1, b], omega[2, b]
        v[0, i] = mom[0, b] / mass[b] + w1 * d2 - w2 * d1
        v[1, i] = mom[1, b] / mass[b] + w2 * d0 - w0 * d2
        v[2, i] = mom[2, b] / mass[b] + w0 * d1 - w1 * d0


@njit(cache=True)
def sum_forces(x, a, m, rigid_id, com, force, torque):
    """F = sum m_i a_i and tau = sum (x_i - x_cm) x m_i a_i per body -> force, torque (3, B)."""
    force[:] = 0.0
    torque[:] = 0.0
    for i in range(x.shape[1]):
        b = rigid_id[i]
        if b < 0:
            continue
        f0, f1, f2 = m[i] * a[0, i], m[i] * a[1, i], m[i] * a[2, i]
        r0, r1, r2 = x[0, i] - com[0, b], x[1, i] - com[1, b], x[2, i] - com[2, b]
        force[0, b] += f0
        force[1, b] += f1
        force[2, b] += f2
        torque[0, b] += r1 * f2 - r2 * f1
        torque[1, b] += r2 * f0 - r0 * f2
        torque[2, b] += r0 * f1 - r1 * f0


@njit(cache=True)
def kick_bodies(mass, quat, mom, ang, inv_ib, force, torque, driven, dt, omega):
    """Second half kick: P, L += (F, tau) dt/2 and the new omega (driven bodies skipped)."""
    for b in range(mass.shape[0]):
        if driven[b]:
            continue
        for k in range(3):
            mom[k, b] += 0.5 * dt * force[k, b]
            ang[k, b] += 0.5 * dt * torque[k, b]
        w0, w1, w2 = _omega(quat[:, b], inv_ib, ang, b)
        omega[0, b], omega[1, b], omega[2, b] = w0, w1, w2


@njit(cache=True)
def max_body_acceleration(x, a, m, rigid_id, mass, com, quat, inv_ib, driven, force, torque,
                          reach):
    """max over free bodies of |F| / M + |alpha| r_max, alpha = I^-1 tau: the largest
    acceleration a particle of a body gets from the forces ``a`` (3, N) on its particles
    (force, torque, reach: (3, B), (3, B), (B,) scratch). Pair forces inside one body
    cancel in F and tau, so they do not count (kinematic bodies are skipped)."""
    nb = force.shape[1]
    if nb == 0:
        return 0.0
    sum_forces(x, a, m, rigid_id, com, force, torque)
    reach[:] = 0.0
    for i in range(x.shape[1]):
        b = rigid_id[i]
        if b >= 0:
            r0, r1, r2 = x[0, i] - com[0, b], x[1, i] - com[1, b], x[2, i] - com[2, b]
            reach[b] = max(reach[b], np.sqrt(r0 * r0 + r1 * r1 + r2 * r2))
    worst = 0.0
    for b in range(nb):
        if driven[b] or mass[b] <= 0.0:
            continue
        lin = np.sqrt(force[0, b] ** 2 + force[1, b] ** 2 + force[2, b] ** 2) / mass[b]
        w0, w1, w2 = _omega(quat[:, b], inv_ib, torque, b)  # I^-1 tau, as omega = I^-1 L
        worst = max(worst, lin + np.sqrt(w0 * w0 + w1 * w1 + w2 * w2) * reach[b])
    return worst


def path_displacement(keys, t):
    """Displacement (3,) of a keyframed path (K, 4) rows [t, dx, dy, dz] at time t:
    piecewise linear, held before the first and after the last key."""
    keys = np.asarray(keys, dtype=np.float64)
    return np.array([np.interp(t, keys[:, 0], keys[:, k]) for k in (1, 2, 3)])


# ------------------------------------------------------------------------------ bodies

class RigidBodies(Effect):
    """Every rigid body of a run (B bodies; arrays by body index unless noted).

    Attributes
    ----------
    mass : (B,) kg.  com : (3, B) centre of mass (m).
    quat : (4, B) orientation, unit quaternion (w, x, y, z), body frame to world.
    mom : (3, B) linear momentum P (kg m/s).  ang : (3, B) angular momentum L about the
    centre of mass (kg m^2/s).  omega : (3, B) angular velocity (rad/s).
    inertia_body : (3, 3, B) inertia tensor of the point masses in the body frame
    (kg m^2); inv_inertia_body its (pseudo-)inverse: a body of one particle or of one row
    of particles cannot spin about the row, and its pseudo-inverse gives it no such spin.
    Point masses keep L = sum m r x v exact for the particles, which is what merging and
    splitting bodies must conserve (a particle's own spin is not tracked).
    force, torque : (3, B) the last summed force (N) and torque (N m).
    driven : (B,) bool, kinematic (path) bodies.  paths : list of (K, 4) arrays or None.
    r_body : (3, N) by pid, each particle's position in its body's frame (m).
    body_of_pid : (N,) int32 by pid, the body index (-1 for other particles).
    """

    # per-particle arrays (sim/registry.py), by pid, set when the membership changes; the
    # rest are per body
    PARTICLE_ARRAYS = {"r_body": (PID, TABLE), "body_of_pid": (PID, TABLE)}

    name = "rigid"  # integrated by the strategies themselves (drift, kick, impulse, move)

    def __init__(self, n, spacing):
        self.spacing = spacing
        self.r_body = np.zeros((3, n))
        self.body_of_pid = np.full(n, -1, dtype=np.int32)
        self._empty()

    def _empty(self):
        z = np.zeros
        self.mass, self.com, self.quat = z(0), z((3, 0)), z((4, 0))
        self.mom, self.ang, self.omega = z((3, 0)), z((3, 0)), z((3, 0))
        self.inertia_body, self.inv_inertia_body = z((3, 3, 0)), z((3, 3, 0))
        self.force, self.torque = z((3, 0)), z((3, 0))
        self.driven = np.zeros(0, dtype=np.bool_)
        self.paths = []
        self._reach, self._f, self._tau = z(0), z((3, 0)), z((3, 0))

    @property
    def count(self):
        return len(self.mass)

    def rebuild(self, state, labels, paths=None):
        """(Re)make the bodies from per-pid ``labels`` (body index >= 0, -1 none), with mass,
        centre of mass, inertia, P and L from the particles' current positions, masses
        and velocities (so a merge or split conserves linear and angular momentum).
        ``paths`` : list (one per body) of keyframe arrays or None. Sets state.rigid_id.
        The body frame of a rebuilt body is the world frame at the time of the rebuild."""
        labels = np.asarray(labels, dtype=np.int32)
        nb = int(labels.max()) + 1 if len(labels) and labels.max() >= 0 else 0
        self.body_of_pid[:] = labels
        if nb == 0:
            self._empty()
            state.rigid_id[:] = -1
            return
        x = state.in_output_order("x").T      # (3, N) by pid
        v = state.in_output_order("v").T
        m = state.in_output_order("mass")
        sel = labels >= 0
        lab, xs, vs, ms = labels[sel], x[:, sel], v[:, sel], m[sel]
        mass = np.bincount(lab, ms, minlength=nb)
        com = np.stack([np.bincount(lab, ms * xs[k], minlength=nb) for k in range(3)]) / mass
        r = xs - com[:, lab]
        vc = vs
        mom = np.stack([np.bincount(lab, ms * vc[k], minlength=nb) for k in range(3)])
        rxv = np.cross(r.T, (ms * vc).T).T
        ang = np.stack([np.bincount(lab, rxv[k], minlength=nb) for k in range(3)])
        inertia = np.zeros((3, 3, nb))
        r2 = (r ** 2).sum(axis=0)
        for a in range(3):
            for c in range(3):
                val = -ms * r[a] * r[c] + (r2 * ms if a == c else 0.0)
                inertia[a, c] = np.bincount(lab, val, minlength=nb)
        self.mass, self.com = mass, np.ascontiguousarray(com)
        self.quat = np.zeros((4, nb))
        self.quat[0] = 1.0
        self.mom, self.ang = np.ascontiguousarray(mom), np.ascontiguousarray(ang)
        self.inertia_body = inertia
        scale = np.maximum(np.abs(inertia).max(axis=(0, 1)), 1e-300)
        self.inv_inertia_body = np.ascontiguousarray(np.stack(
            [np.linalg.pinv(inertia[:, :, b] / scale[b], rcond=1e-10, hermitian=True)
             / scale[b] for b in range(nb)], axis=-1))
        self.force, self.torque = np.zeros((3, nb)), np.zeros((3, nb))
        self.omega = np.zeros((3, nb))
        self.paths = list(paths) if paths is not None else [None] * nb
        self.driven = np.array([p is not None for p in self.paths], dtype=np.bool_)
        for b in range(nb):
            self.omega[:, b] = self.world_inverse_inertia(b) @ self.ang[:, b]
        self.r_body[:] = 0.0
        self.r_body[:, sel] = r
        state.rigid_id[:] = labels[state.pid]
        # the particles now move as their body: v = P/M + omega x r (same P and L)
        place_particles(state.x, state.v, state.rigid_id, state.pid, self.r_body, self.mass,
                        self.com, self.quat, self.mom, self.omega)

    def rotation(self, b):
        """World rotation matrix (3, 3) of body b."""
        return np.array(_rotation(*self.quat[:, b])).reshape(3, 3)

    def world_inverse_inertia(self, b):
        r = self.rotation(b)
        return r @ self.inv_inertia_body[:, :, b] @ r.T

    def kinetic_energy(self):
        """Translational plus rotational kinetic energy of every body (B,) J."""
        lin = 0.5 * (self.mom ** 2).sum(axis=0) / self.mass if self.count else np.zeros(0)
        rot = np.array([0.5 * self.ang[:, b] @ self.omega[:, b] for b in range(self.count)])
        return lin + rot

    # -- the two halves of the step ----------------------------------------------------
    def drift(self, state, dt, t_end):
        """Half kick with the last forces, move the bodies over dt (driven ones to their
        path at ``t_end``), and place their particles."""
        if not self.count:
            return
        drift_bodies(self.mass, self.com, self.quat, self.mom, self.ang, self.inv_inertia_body,
                     self.force, self.torque, self.driven, dt, self.omega)
        for b in np.flatnonzero(self.driven):
            # the path's increment over the step (not start + displacement: a rebuild,
            # when matter freezes onto the body or melts off it, moves its centre of mass)
            step = (path_displacement(self.paths[b], t_end)
                    - path_displacement(self.paths[b], t_end - dt))
            self.mom[:, b] = self.mass[b] * step / dt
            self.com[:, b] += step
            self.ang[:, b] = 0.0
            self.omega[:, b] = 0.0
        place_particles(state.x, state.v, state.rigid_id, state.pid, self.r_body, self.mass,
                        self.com, self.quat, self.mom, self.omega)

    def kick(self, state, dt):
        """Sum the new particle forces into each body, second half kick, particle velocities."""
        if not self.count:
            return
        sum_forces(state.x, state.a, state.mass, state.rigid_id, self.com, self.force,
                   self.torque)
        kick_bodies(self.mass, self.quat, self.mom, self.ang, self.inv_inertia_body,
                    self.force, self.torque, self.driven, dt, self.omega)
        place_particles(state.x, state.v, state.rigid_id, state.pid, self.r_body, self.mass,
                        self.com, self.quat, self.mom, self.omega)

    # -- the semi-implicit Euler step of the incompressible solver (solvers/dfsph.py) --
    def impulse(self, state, acc, dt):
        """P, L += (F, tau) dt with the force and torque of the particle accelerations
        ``acc`` (3, N) summed over each body; particle velocities follow (driven bodies
        keep their path's)."""
        if not self.count:
            return
        sum_forces(state.x, acc, state.mass, state.rigid_id, self.com, self.force,
                   self.torque)
        # kick_bodies adds (F, tau) dt/2: twice the half step is one whole kick
        kick_bodies(self.mass, self.quat, self.mom, self.ang, self.inv_inertia_body,
                    self.force, self.torque, self.driven, 2.0 * dt, self.omega)
        place_particles(state.x, state.v, state.rigid_id, state.pid, self.r_body, self.mass,
                        self.com, self.quat, self.mom, self.omega)

    def move(self, state, dt, t_end):
        """Move the bodies over dt with their present momenta (no kick), driven ones along
        their path to ``t_end``, and place their particles."""
        if not self.count:
            return
        self.force[:] = 0.0
        self.torque[:] = 0.0
        self.drift(state, dt, t_end)

    def prime(self, state):
        """Forces of the initial state (after the first force pass)."""
        if self.count:
            sum_forces(state.x, state.a, state.mass, state.rigid_id, self.com, self.force,
                       self.torque)

    def max_acceleration(self, state):
        """The largest acceleration (m/s^2) the particle forces ``state.a`` give a point
        of a free body (the force bound of the time step; 0 without bodies)."""
        if not self.count:
            return 0.0
        if self._reach.shape[0] != self.count:
            self._reach = np.zeros(self.count)
            self._f, self._tau = np.zeros((3, self.count)), np.zeros((3, self.count))
        return max_body_acceleration(state.x, state.a, state.mass, state.rigid_id, self.mass,
                                     self.com, self.quat, self.inv_inertia_body, self.driven,
                                     self._f, self._tau, self._reach)

    def frame_data(self, body_id_of_pid):
        """Per-body datasets of a frame: the body_id (the solid component the rigid body
        belongs to), mass, centre of mass, orientation, velocity, angular velocity and
        angular momentum; vectors as (B, 3), the quaternion as (B, 4) w, x, y, z."""
        nb = self.count
        bid = np.full(nb, -1, dtype=np.int32)
        for b in range(nb):
            members = np.flatnonzero(self.body_of_pid == b)
            if len(members):
                bid[b] = body_id_of_pid[members[0]]
        return {
            "body_id": bid,
            "mass": self.mass.copy(),
            "center_of_mass": self.com.T.copy(),
            "orientation": self.quat.T.copy(),
            "velocity": (self.mom / self.mass).T.copy() if nb else np.zeros((0, 3)),
            "angular_velocity": self.omega.T.copy(),
            "angular_momentum": self.ang.T.copy(),
            "kinematic": self.driven.copy(),
        }
