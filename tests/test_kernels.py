"""Checks of the SPH smoothing kernels in ``sphpipe.sim.kernels``.

Sources of the kernels under test (the formulas are restated next to each use):

* poly6      W = 315 / (64 pi h^9) (h^2 - r^2)^3                 Müller, Charypar, Gross 2003, Eq. 20
* spiky      W = 15 / (pi h^6) (h - r)^3                         Müller, Charypar, Gross 2003, Eq. 21
* viscosity  W = 15 / (2 pi h^3) (-r^3/(2h^3) + r^2/h^2 + h/(2r) - 1),
             lap W = 45 / (pi h^6) (h - r)                       Müller, Charypar, Gross 2003, Eq. 22
* elastic    W = c (2h/pi) (cos((r + h) pi / (2h)) + 1),
             c = pi / (8 h^4 (pi/3 - 8/pi + 16/pi^2))            Solenthaler et al. 2007, §Elastic Bodies

Every kernel has compact support r < h and is normalised to 1 over the 3-D ball of
radius h. Gradients are the scalar dW/dr; the module's convention for the vector
gradient with respect to x_i is dW/dr * (x_i - x_j) / r.

The reference values are computed here with numpy only (no scipy): Gauss-Legendre
quadrature on [0, h] and central finite differences with steps chosen so that both
truncation and round-off stay well below the asserted tolerances.
"""

import math

import numpy as np
import pytest

from sphpipe.sim import kernels as K

H_VALUES = (0.01, 0.37)

# name -> (W(r, h), dW/dr(r, h) or None). The viscosity kernel has no *_dr: the
# solver only uses its Laplacian.
KERNELS = {
    "poly6": (K.poly6, K.poly6_dr),
    "spiky": (K.spiky, K.spiky_dr),
    "viscosity": (K.viscosity, None),
    "elastic": (K.elastic, K.elastic_dr),
    "wendland": (K.wendland, K.wendland_dr),
}
GRADIENTS = {name: (w, dw) for name, (w, dw) in KERNELS.items() if dw is not None}


def _vec(f, r, h):
    """Evaluate a scalar Numba kernel ``f(r, h)`` at every entry of the array ``r``."""
    return np.array([f(float(ri), h) for ri in np.ravel(r)]).reshape(np.shape(r))


def _gauss_legendre(h, n=64):
    """Nodes and weights of the n-point Gauss-Legendre rule on [0, h]."""
    t, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * h * (t + 1.0), 0.5 * h * w


def _ball_integral(f, h, weight=lambda r: 1.0, n=64):
    """Integral over the 3-D ball of radius h of weight(r) * f(r, h), as 4 pi r^2 dr."""
    r, w = _gauss_legendre(h, n)
    return float(np.sum(w * 4.0 * math.pi * r * r * weight(r) * _vec(f, r, h)))


def _interior(h, n=9, lo=0.05, hi=0.95):
    """n distances spread over (lo h, hi h), away from r = 0 and from the support edge."""
    return np.linspace(lo, hi, n) * h


# --- normalisation -------------------------------------------------------------------


@pytest.mark.parametrize("h", H_VALUES)
@pytest.mark.parametrize("name", list(KERNELS))
def test_kernel_integrates_to_one_over_ball(name, h):
    # 4 pi r^2 W(r) is a polynomial in r of degree <= 8 for poly6, spiky and viscosity
    # (r^2 cancels viscosity's h/(2r) term), which a 64-point Gauss-Legendre rule
    # integrates exactly; for the cosine kernel the integrand is entire and the rule
    # converges to round-off long before 64 points. So the quadrature error is ~1e-15,
    # and 1e-6 relative leaves a wide margin for round-off while any mistake in a
    # normalisation constant (a wrong power of h, 64 vs 32, a dropped pi) is O(1).
    w, _ = KERNELS[name]
    assert _ball_integral(w, h) == pytest.approx(1.0, rel=1e-6)


def test_quadrature_is_not_blind_to_a_wrong_constant():
    # Guard for the test above: a poly6 with the 2-D constant 4/(pi h^8) instead of
    # 315/(64 pi h^9) must not pass it.
    def poly6_wrong(r, h):
        return 4.0 / (math.pi * h**8) * (h * h - r * r) ** 3 if r < h else 0.0

    assert _ball_integral(poly6_wrong, 0.37) != pytest.approx(1.0, rel=1e-6)


@pytest.mark.parametrize("h", H_VALUES)
def test_elastic_constant_matches_solenthaler(h):
    # c = pi / (8 h^4 (pi/3 - 8/pi + 16/pi^2)) (Solenthaler et al. 2007), and W(0) = c 2h/pi.
    c = math.pi / (8.0 * h**4 * (math.pi / 3.0 - 8.0 / math.pi + 16.0 / math.pi**2))
    assert K.elastic_c(h) == pytest.approx(c, rel=1e-14)
    assert K.elastic(0.0, h) == pytest.approx(c * 2.0 * h / math.pi, rel=1e-14)


# --- support and sign ----------------------------------------------------------------


@pytest.mark.parametrize("h", H_VALUES)
@pytest.mark.parametrize("name", list(KERNELS))
def test_kernel_vanishes_outside_support(name, h):
    w, dw = KERNELS[name]
    outside = [h, h * (1.0 + 1e-12), np.nextafter(h, np.inf), 1.5 * h, 2.0 * h, 1e3 * h]
    for r in outside:
        assert w(r, h) == 0.0, r
        if dw is not None:
            assert dw(r, h) == 0.0, r
    if name == "viscosity":
        assert K.viscosity_lap(h, h) == 0.0
        assert K.viscosity_lap(2.0 * h, h) == 0.0


@pytest.mark.parametrize("h", H_VALUES)
@pytest.mark.parametrize("name", list(KERNELS))
def test_kernel_positive_and_non_increasing_inside(name, h):
    w, _ = KERNELS[name]
    # Viscosity is singular (h/(2r)) at r = 0, so it is sampled from a small r > 0 on.
    r0 = 1e-3 * h if name == "viscosity" else 0.0
    r = np.linspace(r0, h, 4001)[:-1]  # [r0, h)
    vals = _vec(w, r, h)
    assert np.all(np.isfinite(vals))
    assert np.all(vals >= 0.0)
    # strictly positive away from the support edge
    assert np.all(vals[r < 0.99 * h] > 0.0)
    assert np.all(np.diff(vals) <= 0.0)


# --- gradients -----------------------------------------------------------------------


@pytest.mark.parametrize("h", H_VALUES)
@pytest.mark.parametrize("name", list(GRADIENTS))
def test_gradient_matches_central_difference(name, h):
    w, dw = GRADIENTS[name]
    # Step 1e-5 h: truncation error ~ eps^2 W'''/6 is ~1e-8 relative even at r = 0.95 h
    # where spiky's (h - r)^2 gradient is smallest; round-off ~ 1e-16 W / (eps W') is
    # ~1e-11. Hence 1e-6 relative.
    eps = 1e-5 * h
    for r in _interior(h):
        fd = (w(r + eps, h) - w(r - eps, h)) / (2.0 * eps)
        assert dw(r, h) == pytest.approx(fd, rel=1e-6), r


@pytest.mark.parametrize("h", H_VALUES)
@pytest.mark.parametrize("name", list(GRADIENTS))
def test_gradient_is_negative_inside(name, h):
    _, dw = GRADIENTS[name]
    r = np.linspace(1e-3 * h, 0.999 * h, 500)
    g = _vec(dw, r, h)
    assert np.all(g < 0.0)
    assert dw(0.0, h) <= 0.0


@pytest.mark.parametrize("name", list(GRADIENTS))
def test_vector_gradient_points_from_i_towards_j(name):
    # dW/dr < 0 and grad_i W = dW/dr (x_i - x_j) / r, so grad_i W points from x_i
    # towards x_j (W grows as x_i approaches x_j), and -grad_i W points away from x_j:
    # the spiky pressure term -sum (p_i + p_j)/2 ... grad W is repulsive.
    # Checked against a central difference of W(|x_i - x_j|) in x_i.
    w, dw = GRADIENTS[name]
    h = 0.37
    xi = np.array([0.11, -0.05, 0.07])
    xj = np.array([0.02, 0.06, -0.04])
    d = xi - xj
    r = float(np.linalg.norm(d))
    assert 0.0 < r < h
    grad = dw(r, h) * d / r
    eps = 1e-6 * h
    fd = np.empty(3)
    for k in range(3):
        e = np.zeros(3)
        e[k] = eps
        fd[k] = (w(float(np.linalg.norm(d + e)), h) - w(float(np.linalg.norm(d - e)), h)) / (2 * eps)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())
    assert np.dot(grad, xj - xi) > 0.0
    assert np.dot(-grad, xi - xj) > 0.0


@pytest.mark.parametrize("h", H_VALUES)
def test_spiky_gradient_does_not_vanish_at_origin(h):
    # Müller 2003: the spiky gradient tends to -3 * 15/(pi h^6) * h^2 = -45/(pi h^4)
    # as r -> 0, unlike poly6's, which vanishes there (particles cluster under poly6).
    limit = -45.0 / (math.pi * h**4)
    for r in (0.0, 1e-12 * h, 1e-8 * h):
        assert K.spiky_dr(r, h) == pytest.approx(limit, rel=1e-7)
    assert K.poly6_dr(0.0, h) == 0.0
    assert abs(K.poly6_dr(1e-8 * h, h)) < 1e-6 * abs(limit)
    # The cosine kernel keeps a gradient of -c at r = 0 (Solenthaler 2007).
    assert K.elastic_dr(0.0, h) == pytest.approx(-K.elastic_c(h), rel=1e-14)


# --- viscosity Laplacian ---------------------------------------------------------------


@pytest.mark.parametrize("h", H_VALUES)
def test_viscosity_laplacian_positive_inside(h):
    r = np.linspace(0.0, h, 1001)[:-1]
    lap = _vec(K.viscosity_lap, r, h)
    assert np.all(lap > 0.0)
    assert K.viscosity_lap(0.0, h) == pytest.approx(45.0 / (math.pi * h**5), rel=1e-14)


@pytest.mark.parametrize("h", H_VALUES)
def test_viscosity_laplacian_matches_radial_laplacian(h):
    # Radial Laplacian of a radial function: W'' + (2/r) W'. The h/(2r) term makes
    # W'' and (2/r) W' large and opposite near r = 0 (~1/q^3 each), so finite
    # differences lose accuracy there; sampled on [0.25 h, 0.95 h]. Step 2e-5 h
    # balances truncation (~eps^2/q^5) and round-off (~1e-16 W / eps^2): both are
    # below ~1e-6 relative, hence 1e-5.
    eps = 2e-5 * h
    w = K.viscosity
    for r in _interior(h, n=8, lo=0.25, hi=0.95):
        wp, w0, wm = w(r + eps, h), w(r, h), w(r - eps, h)
        d2 = (wp - 2.0 * w0 + wm) / (eps * eps)
        d1 = (wp - wm) / (2.0 * eps)
        assert K.viscosity_lap(r, h) == pytest.approx(d2 + 2.0 / r * d1, rel=1e-5), r


@pytest.mark.parametrize("h", H_VALUES)
def test_viscosity_laplacian_matches_rw_form(h):
    # Same Laplacian as (1/r) d^2(r W)/dr^2; r W is a quartic polynomial in r with no
    # singularity, so this form can be checked over the whole interior, near r = 0
    # too, at 1e-6 (second difference of a quartic: truncation ~eps^2 W''''/12, tiny).
    eps = 1e-4 * h

    def rw(r):
        return r * K.viscosity(r, h)

    for r in _interior(h, n=12, lo=0.02, hi=0.98):
        lap_fd = (rw(r + eps) - 2.0 * rw(r) + rw(r - eps)) / (eps * eps) / r
        assert K.viscosity_lap(r, h) == pytest.approx(lap_fd, rel=1e-6), r


@pytest.mark.parametrize("h", H_VALUES)
def test_viscosity_laplacian_second_moment_is_six(h):
    # int_ball r^2 lap W_visc dV = 4 pi * 45/(pi h^6) int_0^h r^4 (h - r) dr
    #                            = 180/h^6 * h^6 (1/5 - 1/6) = 6.
    # Why the solver needs it: the SPH Laplacian of a field f at x_i is
    #   int (f(x) - f(x_i)) lap W(|x - x_i|) dV.
    # For a quadratic f, f(x) - f(x_i) = g.d + d^T H d / 2 with d = x - x_i; the linear
    # term vanishes by symmetry and the quadratic one gives
    #   (1/2) sum_k H_kk int d_k^2 lap W dV = tr(H) * (1/6) int r^2 lap W dV,
    # which equals the true Laplacian tr(H) exactly when this moment is 6.
    # The integrand is a quintic polynomial, so Gauss-Legendre is exact to round-off.
    moment = _ball_integral(K.viscosity_lap, h, weight=lambda r: r * r)
    assert moment == pytest.approx(6.0, rel=1e-8)


@pytest.mark.parametrize("h", H_VALUES)
def test_wendland_gradient_factor_is_minus_dw_dr_over_r(h):
    # K.wendland_gf(r, h) = -(dW/dr)/r, the factor the incompressible solver's pair list
    # stores (the vector gradient is -gf (x_i - x_j)); compared with wendland_dr, itself
    # checked against finite differences above, to round-off (1e-12 relative), and 0 at
    # and beyond the support, finite at r = 0 (coincident particles).
    r = _interior(h)
    want = -_vec(K.wendland_dr, r, h) / r
    got = _vec(K.wendland_gf, r, h)
    assert np.allclose(got, want, rtol=1e-12, atol=0.0)
    assert K.wendland_gf(h, h) == 0.0 and K.wendland_gf(1.5 * h, h) == 0.0
    assert K.wendland_gf(0.0, h) == pytest.approx(210.0 / (math.pi * h**5), rel=1e-14)


@pytest.mark.parametrize("h", H_VALUES)
def test_normalisation_constants_are_the_kernels_own(h):
    # the constants the branch-free pair loops (fluid.py, boundary.py, heat.py) take from
    # kernels.py are those of the kernels themselves (each checked by quadrature above):
    # W(0) = wendland_c, -(dW/dr)/r at 0 = wendland_gf_c, lap W(0) = viscosity_lap_c h,
    # exactly; wendland_gf_c's scale multiplies it (to round-off)
    assert K.wendland(0.0, h) == K.wendland_c(h)
    assert K.wendland_gf(0.0, h) == K.wendland_gf_c(h)
    assert K.viscosity_lap(0.0, h) == K.viscosity_lap_c(h) * h
    assert K.wendland_gf_c(h, 1.05) == pytest.approx(1.05 * K.wendland_gf_c(h), rel=1e-15)


# --- Akinci 2013's force profiles (sim/fluid/surface_tension.py) ----------------------------


def _piecewise_integral(f, h, pieces, n=64):
    """4 pi int_0^h f(r) r^2 dr by Gauss-Legendre on each piece [a h, b h] (exact for the
    polynomial pieces of the cohesion profile)."""
    x, wts = np.polynomial.legendre.leggauss(n)
    total = 0.0
    for a, b in pieces:
        r = 0.5 * (b - a) * h * x + 0.5 * (a + b) * h
        total += 0.5 * (b - a) * h * sum(wi * f(ri, h) * ri * ri for wi, ri in zip(wts, r))
    return 4.0 * math.pi * total


@pytest.mark.parametrize("h", H_VALUES)
def test_cohesion_profile_has_akincis_constant(h):
    # Akinci, Akinci, Teschner 2013, Eq. 2: C(r) = 32/(pi h^9) ((h-r)^3 r^3 beyond h/2,
    # 2 (h-r)^3 r^3 - h^6/64 within). With q = r/h its volume integral is
    # 128 int_0^1 q^2 g(q) dq, a pure number computed here by exact polynomial integration
    # (numpy.polynomial); the quadrature of the code's C must match to 1e-10 relative (a
    # wrong power of h or constant is O(1)). Continuous at h/2, where it is 1/(2 pi h^3);
    # zero at the root of 2 (1-q)^3 q^3 = 1/64 and at h.
    P = np.polynomial.Polynomial
    g = P([0, 1]) ** 3 * P([1, -1]) ** 3
    q2 = P([0, 0, 1])
    inner = (q2 * (2 * g - 1.0 / 64.0)).integ()
    outer = (q2 * g).integ()
    want = 128.0 * ((inner(0.5) - inner(0.0)) + (outer(1.0) - outer(0.5)))
    got = _piecewise_integral(K.cohesion, h, [(0.0, 0.5), (0.5, 1.0)])
    assert got == pytest.approx(want, rel=1e-10)
    half = 1.0 / (2.0 * math.pi * h**3)
    assert K.cohesion(0.5 * h, h) == pytest.approx(half, rel=1e-12)
    assert K.cohesion(0.5 * h * (1 + 1e-9), h) == pytest.approx(half, rel=1e-6)
    root = [r.real for r in (2 * g - 1.0 / 64.0).roots() if abs(r.imag) < 1e-12 and 0 < r.real < 0.5][0]
    assert abs(K.cohesion(root * h, h)) < 1e-9 * half
    assert K.cohesion(0.9 * root * h, h) < 0.0 < K.cohesion(1.1 * root * h, h)
    assert K.cohesion(h, h) == 0.0 and K.cohesion(1.2 * h, h) == 0.0


@pytest.mark.parametrize("h", H_VALUES)
def test_adhesion_profile_peaks_at_three_quarters_of_h(h):
    # Eq. 7: A(r) = 0.007 / h^3.25 (-4 r^2 / h + 6 r - 2 h)^(1/4) on (h/2, h], 0 elsewhere:
    # the bracket is -(4/h)(r - h/2)(r - h), largest at 3h/4 where it is h/4, so
    # A(3h/4) = 0.007 / (sqrt(2) h^3); it is zero at and inside h/2 and at h.
    peak = 0.007 / (math.sqrt(2.0) * h**3)
    assert K.adhesion(0.75 * h, h) == pytest.approx(peak, rel=1e-12)
    r = np.linspace(0.5, 1.0, 2001)[1:-1] * h
    vals = np.array([K.adhesion(v, h) for v in r])
    assert vals.max() <= peak * (1 + 1e-12) and abs(r[vals.argmax()] / h - 0.75) < 1e-3
    assert K.adhesion(0.5 * h, h) == 0.0 and K.adhesion(0.3 * h, h) == 0.0
    assert K.adhesion(h, h) == 0.0
