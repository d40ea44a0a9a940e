"""SPH smoothing kernels with compact support radius ``h`` (m).

Müller, Charypar, Gross 2003, *Particle-Based Fluid Simulation for Interactive
Applications* (poly6, spiky, viscosity), the cosine elasticity kernel of
Solenthaler et al. 2007, §Elastic Bodies, and Wendland's C2 kernel, the solver's
density and pressure kernel (why: :mod:`sphpipe.sim.fluid.equation_of_state`). Every kernel is normalised so that its
3-D integral over the ball of radius ``h`` is 1; the normalisation constant sits
beside each kernel and ``tests/test_kernels.py`` checks it by quadrature.

All functions take a distance ``r >= 0`` (m) and return 0 for ``r >= h``. Gradients
are returned as the scalar ``dW/dr`` (1/m⁴); the vector gradient with respect to
``x_i`` is ``dW/dr * (x_i - x_j) / r``.
"""

import math

from numba import njit

PI = math.pi


# --- poly6: density estimate (Müller 2003, Eq. 20) -------------------------------
# W(r) = 315 / (64 pi h^9) (h^2 - r^2)^3
@njit(cache=True, inline="always")
def poly6(r, h):
    if r >= h:
        return 0.0
    d = h * h - r * r
    return 315.0 / (64.0 * PI * h**9) * d * d * d


@njit(cache=True, inline="always")
def poly6_dr(r, h):
    if r >= h:
        return 0.0
    d = h * h - r * r
    return -6.0 * r * 315.0 / (64.0 * PI * h**9) * d * d


# --- spiky: pressure gradient (Müller 2003, Eq. 21) ------------------------------
# W(r) = 15 / (pi h^6) (h - r)^3; its gradient does not vanish at r -> 0, which
# keeps particles from clustering under pressure.
@njit(cache=True, inline="always")
def spiky(r, h):
    if r >= h:
        return 0.0
    d = h - r
    return 15.0 / (PI * h**6) * d * d * d


@njit(cache=True, inline="always")
def spiky_dr(r, h):
    if r >= h:
        return 0.0
    d = h - r
    return -45.0 / (PI * h**6) * d * d


# --- viscosity kernel (Müller 2003, Eq. 22) -------------------------------------
# W(r) = 15 / (2 pi h^3) (-r^3/(2h^3) + r^2/h^2 + h/(2r) - 1), Laplacian
# 45 / (pi h^6) (h - r) > 0, so viscosity only ever damps relative velocity.
@njit(cache=True, inline="always")
def viscosity(r, h):
    if r >= h:
        return 0.0
    q = r / h
    return 15.0 / (2.0 * PI * h**3) * (-0.5 * q**3 + q * q + 0.5 / q - 1.0)


@njit(cache=True, inline="always")
def viscosity_lap_c(h):
    """45 / (pi h^6) (1/m^6): the Laplacian is viscosity_lap_c(h) (h - r) inside h."""
    return 45.0 / (PI * h**6)


@njit(cache=True, inline="always")
def viscosity_lap(r, h):
    if r >= h:
        return 0.0
    return viscosity_lap_c(h) * (h - r)


# --- cosine elasticity kernel (Solenthaler 2007, §Elastic Bodies) ---------------
# W(r) = c (2h/pi) cos((r + h) pi / (2h)) + c (2h/pi),
# c = pi / (8 h^4 (pi/3 - 8/pi + 16/pi^2)). Its gradient stays non-zero down to
# r -> 0 and its shape is smooth, which keeps sparse or coplanar bond sets stable.
@njit(cache=True, inline="always")
def elastic_c(h):
    return PI / (8.0 * h**4 * (PI / 3.0 - 8.0 / PI + 16.0 / (PI * PI)))


@njit(cache=True, inline="always")
def elastic(r, h):
    if r >= h:
        return 0.0
    c = elastic_c(h)
    return c * (2.0 * h / PI) * (math.cos((r + h) * PI / (2.0 * h)) + 1.0)


@njit(cache=True, inline="always")
def elastic_dr(r, h):
    if r >= h:
        return 0.0
    return -elastic_c(h) * math.sin((r + h) * PI / (2.0 * h))


# --- Wendland C2 (Wendland 1995; Dehnen & Aly 2012 for its use in SPH) ----------
# W(r) = 21 / (2 pi h^3) (1 - q)^4 (1 + 4 q), q = r / h. Its Fourier transform is
# positive, so particles under pressure do not pair up (Dehnen & Aly 2012), and
# -(dW/dr)/r = 210 / (pi h^5) (1 - q)^3 needs no division by r.
@njit(cache=True, inline="always")
def wendland_c(h):
    """21 / (2 pi h^3) (1/m^3): W = wendland_c(h) (1 - q)^4 (1 + 4 q) inside h."""
    return 21.0 / (2.0 * PI * h**3)


@njit(cache=True, inline="always")
def wendland_gf_c(h, scale=1.0):
    """scale 210 / (pi h^5) (1/m^5, times scale): the gradient factor -(dW/dr)/r is
    wendland_gf_c(h) (1 - q)^3 inside h. ``scale`` multiplies 210 before the division, the
    order heat.py's sums were written in (scale 1 gives 210 / (pi h^5) to the bit)."""
    return scale * 210.0 / (PI * h**5)


@njit(cache=True, inline="always")
def wendland(r, h):
    if r >= h:
        return 0.0
    q = r / h
    a = 1.0 - q
    return wendland_c(h) * a * a * a * a * (1.0 + 4.0 * q)


@njit(cache=True, inline="always")
def wendland_dr(r, h):
    if r >= h:
        return 0.0
    q = r / h
    a = 1.0 - q
    return -wendland_gf_c(h) * r * a * a * a


@njit(cache=True, inline="always")
def wendland_gf(r, h):
    """Wendland C2 gradient factor -(dW/dr) / r = 210 / (pi h^5) (1 - q)^3 (1/m^5), 0 for
    r >= h: the vector gradient with respect to x_i is -wendland_gf(r, h) (x_i - x_j), with
    no division by r (finite for coincident particles)."""
    if r >= h:
        return 0.0
    a = 1.0 - r / h
    return wendland_gf_c(h) * a * a * a


# --- Akinci, Akinci, Teschner 2013: cohesion and adhesion profiles --------------
# Not smoothing kernels (they change sign or start at h/2): force profiles of the
# surface-tension model (sim/fluid/surface_tension.py), with the paper's constants.
# Cohesion, Eq. 2: C(r) = 32 / (pi h^9) * { (h - r)^3 r^3            h/2 < r <= h
#                                         { 2 (h - r)^3 r^3 - h^6/64  0 < r <= h/2
# attractive beyond ~0.28 h, repulsive closer, continuous at h/2 (both h^6/64). Its
# volume integral 4 pi int C r^2 dr is a pure number (tests/test_kernels.py).
@njit(cache=True, inline="always")
def cohesion(r, h):
    if r >= h:
        return 0.0
    d = (h - r) * r
    d3 = d * d * d
    c = 32.0 / (PI * h**9)
    if 2.0 * r > h:
        return c * d3
    return c * (2.0 * d3 - h**6 / 64.0)


# Adhesion, Eq. 7: A(r) = 0.007 / h^3.25 (-4 r^2 / h + 6 r - 2 h)^(1/4) for h/2 < r <= h,
# else 0: zero at both ends, largest at 3h/4, where it is 0.007 / (sqrt(2) h^3).
@njit(cache=True, inline="always")
def adhesion(r, h):
    if r >= h or 2.0 * r <= h:
        return 0.0
    return 0.007 / h**3.25 * max(-4.0 * r * r / h + 6.0 * r - 2.0 * h, 0.0) ** 0.25
