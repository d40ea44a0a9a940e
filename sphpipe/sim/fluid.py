"""Weakly compressible SPH fluid: density, equation of state, pressure and viscosity.

Müller, Charypar, Gross 2003 (kernels, symmetrised forces) with the multi-fluid
number-density formulation of Müller, Solenthaler, Keiser, Gross 2005, as used by
Solenthaler et al. 2007 §Fluids, Eqs. 7-9:

    delta_i = sum_j W_poly6(r_ij, h)            number density (1/m^3)
    rho_i   = m_i delta_i                        so each particle keeps its own rest density
    p_i     = k_i (rho_i - rho0_i)               clamped at 0 (see below)
    m_i a_i = -sum_j (p_i + p_j) / (2 delta_i delta_j) grad W_spiky
              + sum_j mu_ij (v_j - v_i) / (delta_i delta_j) lap W_visc

With V = 1/delta this is Eqs. 7-8 multiplied by the particle volume; the pair force
is antisymmetric, so linear momentum is conserved to round-off.

Walls are layers of static boundary particles on the fluid lattice (Akinci et al.
2012's boundary particles, with the lattice volume V0 because the layers are thick
enough to fill a whole kernel support). A boundary particle contributes to the
number density like a fluid particle and pushes with the mirrored pressure p_b = p_i.

Negative pressure is clamped to 0: at the free surface the kernel support is only
partly filled, delta drops below rest and an unclamped p = k (rho - rho0) pulls the
surface into clumps (DESIGN.md, "Solver speed facts"). Clamping removes the tensile
instability at the price of no cohesion, the standard choice in WCSPH for graphics
(SPlisHSPlasH clamps the density the same way).

Inner loops run over ``range(uint64(a), uint64(b))``: unsigned indices let LLVM drop
the negative-index wraparound and vectorise the loop (measured 10.4 -> 3.6 ms per
density pass, DESIGN.md).
"""

import math

import numpy as np
from numba import njit, prange

from .kernels import PI
from .neighbours import row_range


@njit(cache=True, parallel=True, fastmath=True)
def density(x, cells, mass, cell_start, bx, bcell_start, dims, h, rho, delta):
    """Number density and density of every particle, boundary particles included.

    Parameters
    ----------
    x : (N, 3) float64, m, sorted by cell.
    cells : (N,) int64, cell of each sorted particle.
    mass : (N,) float64, kg.
    cell_start, bcell_start : (ncell+1,) int64, particle / boundary cell ranges.
    bx : (Nb, 3) float64, m, boundary particles sorted by cell.
    h : float, support radius (m).
    rho, delta : (N,) float64 outputs, kg/m^3 and 1/m^3.
    """
    h2 = h * h
    c6 = 315.0 / (64.0 * PI * h**9)
    for i in prange(x.shape[0]):
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2]
        s = 0.0
        for dz in range(-1, 2):
            for dy in range(-1, 2):
                a, b = row_range(cell_start, cells[i], dims, dy, dz)
                for j in range(np.uint64(a), np.uint64(b)):
                    d0 = xi0 - x[j, 0]
                    d1 = xi1 - x[j, 1]
                    d2 = xi2 - x[j, 2]
                    r2 = d0 * d0 + d1 * d1 + d2 * d2
                    if r2 < h2:
                        q = h2 - r2
                        s += q * q * q
                a, b = row_range(bcell_start, cells[i], dims, dy, dz)
                for j in range(np.uint64(a), np.uint64(b)):
                    d0 = xi0 - bx[j, 0]
                    d1 = xi1 - bx[j, 1]
                    d2 = xi2 - bx[j, 2]
                    r2 = d0 * d0 + d1 * d1 + d2 * d2
                    if r2 < h2:
                        q = h2 - r2
                        s += q * q * q
        delta[i] = c6 * s
        rho[i] = mass[i] * delta[i]


@njit(cache=True, parallel=True)
def pressure(rho, material, rest_density, gas_constant, p):
    """Equation of state p = k (rho - rho0), clamped at 0 (Solenthaler 2007, Eq. 9)."""
    for i in prange(rho.shape[0]):
        m = material[i]
        p[i] = max(gas_constant[m] * (rho[i] - rest_density[m]), 0.0)


@njit(cache=True, parallel=True, fastmath=True)
def forces(x, v, cells, mass, delta, p, material, viscosity, cell_start,
           bx, bcell_start, dims, h, v0, wall_friction, gravity, acc):
    """Pressure, viscosity and gravity acceleration of every particle.

    Parameters
    ----------
    v0 : float, lattice volume of a boundary particle (m^3).
    wall_friction : float in [0, 1], share of the fluid viscosity acting against the
        (resting) walls; 0 is a free-slip wall.
    gravity : (3,) float64, m/s^2.
    acc : (N, 3) float64 output, m/s^2.
    """
    h2 = h * h
    cgrad = -45.0 / (PI * h**6)   # spiky dW/dr = cgrad (h - r)^2
    clap = 45.0 / (PI * h**6)     # viscosity lap W = clap (h - r)
    for i in prange(x.shape[0]):
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2]
        vi0 = v[i, 0]
        vi1 = v[i, 1]
        vi2 = v[i, 2]
        pi_ = p[i]
        di = delta[i]
        mui = viscosity[material[i]]
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        for dz in range(-1, 2):
            for dy in range(-1, 2):
                a, b = row_range(cell_start, cells[i], dims, dy, dz)
                for j in range(np.uint64(a), np.uint64(b)):
                    d0 = xi0 - x[j, 0]
                    d1 = xi1 - x[j, 1]
                    d2 = xi2 - x[j, 2]
                    r2 = d0 * d0 + d1 * d1 + d2 * d2
                    if r2 < h2 and r2 > 0.0:
                        r = math.sqrt(r2)
                        hr = h - r
                        inv = 1.0 / (di * delta[j])
                        # pressure: -(p_i + p_j)/2 V_i V_j grad W_spiky
                        fp = -0.5 * (pi_ + p[j]) * inv * cgrad * hr * hr / r
                        # viscosity: mu_ij V_i V_j (v_j - v_i) lap W_visc
                        fv = 0.5 * (mui + viscosity[material[j]]) * inv * clap * hr
                        f0 += fp * d0 + fv * (v[j, 0] - vi0)
                        f1 += fp * d1 + fv * (v[j, 1] - vi1)
                        f2 += fp * d2 + fv * (v[j, 2] - vi2)
                a, b = row_range(bcell_start, cells[i], dims, dy, dz)
                for j in range(np.uint64(a), np.uint64(b)):
                    d0 = xi0 - bx[j, 0]
                    d1 = xi1 - bx[j, 1]
                    d2 = xi2 - bx[j, 2]
                    r2 = d0 * d0 + d1 * d1 + d2 * d2
                    if r2 < h2 and r2 > 0.0:
                        r = math.sqrt(r2)
                        hr = h - r
                        inv = v0 / di
                        # mirrored pressure p_b = p_i
                        fp = -pi_ * inv * cgrad * hr * hr / r
                        fv = wall_friction * mui * inv * clap * hr
                        f0 += fp * d0 - fv * vi0
                        f1 += fp * d1 - fv * vi1
                        f2 += fp * d2 - fv * vi2
        im = 1.0 / mass[i]
        acc[i, 0] = f0 * im + gravity[0]
        acc[i, 1] = f1 * im + gravity[1]
        acc[i, 2] = f2 * im + gravity[2]
