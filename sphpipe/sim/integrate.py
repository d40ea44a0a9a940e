"""Leap-Frog time integration (kick-drift-kick form) and the adaptive time step.

Kick-drift-kick is the velocity-Verlet form of Leap-Frog: second order, time
reversible and symplectic for a fixed step, with one force evaluation per step and
velocities available at whole steps for output and viscosity.
"""

import math

from numba import njit, prange


@njit(cache=True, parallel=True)
def kick_drift(x, v, a, dt, movable):
    """v += a dt/2 then x += v dt, for particles with ``movable[i]``; arrays (3, N)."""
    hdt = 0.5 * dt
    for i in prange(x.shape[1]):
        if movable[i]:
            for k in range(3):
                v[k, i] += hdt * a[k, i]
                x[k, i] += dt * v[k, i]


@njit(cache=True, parallel=True)
def accelerate(v, a, dt, movable):
    """v += a dt for particles with ``movable[i]``: a whole step's velocity change (the
    incompressible solver's semi-implicit Euler and its bodies' reactions)."""
    for i in prange(v.shape[1]):
        if movable[i]:
            for k in range(3):
                v[k, i] += dt * a[k, i]


def kick(v, a, dt, movable):
    """v += a dt/2, the closing half kick of a step ``dt``."""
    accelerate(v, a, 0.5 * dt, movable)


@njit(cache=True, parallel=True)
def drift(x, v, dt, movable):
    """x += v dt for particles with ``movable[i]`` (the incompressible solver's
    semi-implicit Euler: velocities are final before positions move)."""
    for i in prange(x.shape[1]):
        if movable[i]:
            for k in range(3):
                x[k, i] += dt * v[k, i]


@njit(cache=True)
def motion_extremes(x, v, a, lo, hi, margin, open_top, escaped, waiting):
    """Largest |v|^2, |a|^2, a non-finite flag and the first particle outside the box.

    Returns (vmax2, amax2, bad, outside): ``bad`` is True when any value is not
    finite, ``outside`` the index of a particle farther than ``margin`` outside
    [lo, hi] (the top is unbounded for an open container; particles that went over
    the walls, ``escaped``, and those parked in an emitter, ``waiting``, are exempt),
    or -1.
    """
    vmax2 = 0.0
    amax2 = 0.0
    bad = False
    outside = -1
    for i in range(x.shape[1]):
        v2 = v[0, i] ** 2 + v[1, i] ** 2 + v[2, i] ** 2
        a2 = a[0, i] ** 2 + a[1, i] ** 2 + a[2, i] ** 2
        if not (math.isfinite(v2) and math.isfinite(a2)
                and math.isfinite(x[0, i] + x[1, i] + x[2, i])):
            bad = True
            return vmax2, amax2, bad, i
        vmax2 = max(vmax2, v2)
        amax2 = max(amax2, a2)
        if outside < 0 and not escaped[i] and not waiting[i]:
            for k in range(3):
                if x[k, i] < lo[k] - margin:
                    outside = i
                elif x[k, i] > hi[k] + margin and not (open_top and k == 2):
                    outside = i
    return vmax2, amax2, bad, outside


def stable_dt(vmax, amax, sound_speed, nu_max, spacing, cfl, dt_min, dt_max):
    """Adaptive time step (s): the smallest of three stability bounds, capped by dt_max.

    - CFL on the speed of sound c = sqrt(k) plus the fastest particle:
      dt <= cfl * spacing / (c + vmax)   (Monaghan 1992)
    - force criterion: dt <= 0.25 sqrt(spacing / amax)   (Monaghan 1992)
    - viscous diffusion: dt <= 0.125 spacing^2 / nu_max  (explicit diffusion bound)

    The result may fall below ``dt_min``; the caller treats that as a blow-up.
    """
    dt = cfl * spacing / (sound_speed + vmax)
    if amax > 0.0:
        dt = min(dt, 0.25 * math.sqrt(spacing / amax))
    if nu_max > 0.0:
        dt = min(dt, 0.125 * spacing * spacing / nu_max)
    return min(dt, dt_max)


@njit(cache=True)
def first_outside(values, ref, lo, hi, skip):
    """Index of the first value that is not finite or lies outside [lo ref_i, hi ref_i],
    skipping where ``skip``; -1 if none. One pass, no allocation: the per-step checks of
    temperature, density and strain (Solver.check_fields)."""
    for i in range(values.shape[0]):
        if skip[i]:
            continue
        x = values[i]
        if not (math.isfinite(x) and lo * ref[i] <= x <= hi * ref[i]):
            return i
    return -1
