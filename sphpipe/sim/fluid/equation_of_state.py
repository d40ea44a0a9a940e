"""Weakly compressible SPH fluid: density, equation of state, pressure and viscosity.

Müller, Charypar, Gross 2003 (symmetrised forces, viscosity kernel) with the
multi-fluid number-density formulation of Müller, Solenthaler, Keiser, Gross 2005, as
used by Solenthaler et al. 2007 §Fluids, Eqs. 7-9:

    delta_i = sum_j W(r_ij, h)                   number density (1/m^3)
    rho_i   = m_i delta_i                         so each particle keeps its own rest density
    p_i     = k_i (rho_i - rho0_i)                clamped at 0 (see below)
    m_i a_i = -sum_j (p_i / delta_i^2 + p_j / delta_j^2) grad W
              + sum_j mu_ij (v_j - v_i) / (delta_i delta_j) lap W_visc

The pair forces are antisymmetric, so linear momentum is conserved to round-off.

Deliberate deviations from the paper, each measured (tests/test_hydrostatic.py,
tests/test_conservation.py, and the notes of issue 2):

1. Eq. 7 as printed (after Müller 2003) averages (p_i + p_j)/2 with one volume V_j.
   Inside the fluid sum_j V_j grad W_ij = 0, so that sum estimates grad(p)/2, not
   grad(p): a resting column then needs twice the hydrostatic pressure (we measured a
   bottom pressure of ~2 rho g H). We use Monaghan's (1992) symmetric form
   p_i/delta_i^2 + p_j/delta_j^2, which estimates grad(p).
2. One kernel, Wendland C2, for the density and (its gradient) the pressure force,
   instead of Müller's poly6 density with a spiky pressure gradient. With the
   gradient of the density kernel the pressure force is minus the derivative of the
   internal energy, so an inviscid closed tank keeps its energy; with poly6 + spiky
   the same tank gained energy exponentially (x1000 in 1 s), an instability the
   numerical viscosity had to fight for ever (a resting column kept bouncing at its
   acoustic period). poly6 with its own gradient conserved energy but let the
   lattice collapse into a noisy glass (pressure scatter 20-40% per layer, the
   bottom layer sinking into the floor): poly6's Fourier transform is not positive,
   the pairing-instability criterion of Dehnen & Aly 2012. Wendland C2 passes it: the
   resting column keeps its layers, pressure scatter ~2% within a layer, and the
   hydrostatic profile's floor pressure is 1.04 rho g H (tests/test_hydrostatic.py).
   The viscosity keeps Müller's viscosity kernel (Eq. 8), whose Laplacian is positive.

Walls are layers of static particles on the fluid lattice with their own number
density and pressure (the "dynamic boundary particles" of Crespo et al. 2007, see
:mod:`sphpipe.sim.fluid.boundary`), so the wall term has the same symmetric form.

Negative pressure is clamped to 0: at the free surface the kernel support is only
partly filled, delta drops below rest and an unclamped p = k (rho - rho0) pulls the
surface into clumps (measured: density swings of +-20% and an imploding block without
wall particles). Clamping removes the tensile instability at the price of no cohesion,
the standard choice in WCSPH for graphics (SPlisHSPlasH clamps the density the same way).

Performance notes (measured, benchmarks/bench_fluid.py): positions and velocities are
(3, N) so each coordinate is a contiguous array; inner loops run over
``range(uint64(a), uint64(b))`` (unsigned indices drop Numba's negative-index
wraparound) and are branch-free (``max(h - r, 0)`` instead of ``if r < h``), which
lets LLVM vectorise them. The i == j term is harmless without a branch: its distance
vector and velocity difference are exactly zero. Wendland's gradient factor
-(dW/dr)/r = 210/(pi h^5) (1 - r/h)^3 needs no division by r.
"""

import math

import numpy as np
from numba import njit, prange

from ..kernels import viscosity_lap_c, wendland_c, wendland_gf_c
from ...grid import CELLS, ROWS, cell_coords, neighbour_cell, neighbour_row
from .viscosity import pair_coefficient, wall_coefficient


@njit(cache=True, parallel=True, fastmath=True)
def density(x, cells, mass, cell_start, bx, bcell_start, wall_near, dims, h, rho, delta):
    """Number density and density of every particle, boundary particles included
    (Wendland C2 kernel, :func:`sphpipe.sim.kernels.wendland`).

    Parameters
    ----------
    x : (3, N) float64, m, sorted by cell.
    cells : (N,) int64, cell of each sorted particle.
    mass : (N,) float64, kg.
    cell_start, bcell_start : (ncell+1,) int64, particle / boundary cell ranges.
    bx : (3, Nb) float64, m, boundary particles sorted by cell.
    wall_near : (ncell,) bool, cells with wall particles within reach; elsewhere the
        wall rows are skipped (most of the fluid never sees a wall).
    h : float, support radius (m).
    rho, delta : (N,) float64 outputs, kg/m^3 and 1/m^3.
    """
    c6 = wendland_c(h)
    ih = 1.0 / h
    px, py, pz = x[0], x[1], x[2]
    bpx, bpy, bpz = bx[0], bx[1], bx[2]
    for i in prange(px.shape[0]):
        xi = px[i]
        yi = py[i]
        zi = pz[i]
        s = 0.0
        ci = cells[i]
        near = wall_near[ci]
        cx, cy, cz = cell_coords(ci, dims)
        for row in range(ROWS):
            a, b = neighbour_row(cell_start, cx, cy, cz, dims, row)
            for j in range(np.uint64(a), np.uint64(b)):
                d0 = xi - px[j]
                d1 = yi - py[j]
                d2 = zi - pz[j]
                q = min(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) * ih, 1.0)
                a = 1.0 - q
                s += a * a * a * a * (1.0 + 4.0 * q)
            if not near:
                continue
            a, b = neighbour_row(bcell_start, cx, cy, cz, dims, row)
            for j in range(np.uint64(a), np.uint64(b)):
                d0 = xi - bpx[j]
                d1 = yi - bpy[j]
                d2 = zi - bpz[j]
                q = min(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) * ih, 1.0)
                a = 1.0 - q
                s += a * a * a * a * (1.0 + 4.0 * q)
        delta[i] = c6 * s
        rho[i] = mass[i] * delta[i]


EMPTY = -2  # cell_body value of a cell without particles (-1: fluid or mixed)


@njit(cache=True, parallel=True)
def contacts(cells, body, shield, cell_start, dims, cell_body, contact):
    """contact[i] = False for a body particle whose 27 surrounding cells hold only its own
    body's particles: then every neighbour within h is its own, its pressure and viscosity
    pairs are all masked (see :func:`forces`), and the force pass skips its row (the inside
    of a big body). True for every other particle (conservative near the surface).

    cell_body : (ncell,) int32 scratch: the one body filling each cell, EMPTY, or -1.
    Cells rather than pairs: on the 40k elastic block a pass over pairs took 3.4 ms (half
    the density pass), this one 1.4 ms (27 lookups per particle).
    """
    for c in prange(cell_body.shape[0]):
        a, b = cell_start[c], cell_start[c + 1]
        if a == b:
            cell_body[c] = EMPTY
            continue
        k = body[a]
        for j in range(a + 1, b):
            if body[j] != k:
                k = -1
                break
        cell_body[c] = k
    for i in prange(cells.shape[0]):
        bi = body[i]
        touch = bi < 0 or shield[i] < 1.0  # its own body's pairs carry some pressure
        if not touch:
            cx, cy, cz = cell_coords(cells[i], dims)
            for n in range(CELLS):
                cn = neighbour_cell(cx, cy, cz, dims, n)
                if cn >= 0:
                    k = cell_body[cn]
                    if k != bi and k != EMPTY:
                        touch = True
        contact[i] = touch


@njit(cache=True, parallel=True)
def pressure(rho, delta, material, rest_rho, gas_constant, p, pd, vol):
    """Equation of state p = k (rho - rho0_i), clamped at 0 (Solenthaler 2007, Eq. 9).

    ``rest_rho`` (N,) is each particle's rest density (State.rest_rho, the material's).
    Measured, and not taken: an elastic particle's own initial density as its rest density
    makes contact between bodies much stiffer (a part-empty surface kernel pushes back as
    soon as another body enters it), but it also pushes fluid away from every solid
    surface, opening a gap around submerged bodies. Contact stiffness comes from k.
    Also the per-particle factors of the pair loops, so that they divide nothing:
    ``pd`` = p / delta^2 (Pa m^6) and ``vol`` = 1 / delta (m^3).
    """
    for i in prange(rho.shape[0]):
        m = material[i]
        p[i] = max(gas_constant[m] * (rho[i] - rest_rho[i]), 0.0)
        vol[i] = 1.0 / delta[i]
        pd[i] = p[i] * vol[i] * vol[i]


@njit(cache=True, parallel=True, fastmath=True)
def forces(x, v, cells, mass, vol, pd, mu, body, shield, contact, cell_start, bx, bcell_start,
           bvol, bpd, wall_near, dims, h, v0, wall_friction, gravity, acc):
    """Pressure, viscosity and gravity acceleration of every particle.

    Parameters
    ----------
    x, v : (3, N) float64, m and m/s, sorted by cell.
    vol, pd : (N,) float64, 1/delta (m^3) and p/delta^2 (Pa m^6), from :func:`pressure`.
    mu : (N,) float64, dynamic viscosity of each particle (Pa s).
    body : (N,) int32, elastic body of each particle (-1: none). Pairs inside one body
        exert no pressure or viscosity on each other: the body's internal response is its
        elasticity alone (sim/solids/elastic.py), so its stiffness is E and not E plus the EOS
        modulus k rho0; pressure still acts between bodies and with fluid and walls.
    shield : (N,) float64 in [0, 1], State.shield (sim/thermal/phase.py): a pair in one body keeps
        the share 1 - min(shield_i, shield_j) of its pressure and viscosity: all of it near
        t_melt or with the material's body_pressure = 1, none between full solids that
        have body_pressure = 0 (the default for materials that never melt).
    contact : (N,) bool, from :func:`contacts`; rows of particles without it are skipped.
    bvol, bpd : (Nb,) float64, the same for the wall particles (:mod:`sphpipe.sim.fluid.boundary`).
    wall_near : (ncell,) bool, cells with wall particles within reach.
    v0 : float, lattice volume of a wall particle (m^3).
    wall_friction : float in [0, 1], share of the fluid viscosity acting against the
        (resting) walls; 0 is a free-slip wall.
    gravity : (3,) float64, m/s^2.
    acc : (3, N) float64 output, m/s^2.
    """
    cw = wendland_gf_c(h)   # Wendland: -(dW/dr)/r = cw (1 - r/h)^3
    ih = 1.0 / h
    clap = viscosity_lap_c(h)   # viscosity: lap W = clap (h - r)
    px, py, pz = x[0], x[1], x[2]
    vx, vy, vz = v[0], v[1], v[2]
    bpx, bpy, bpz = bx[0], bx[1], bx[2]
    for i in prange(px.shape[0]):
        xi = px[i]
        yi = py[i]
        zi = pz[i]
        vxi = vx[i]
        vyi = vy[i]
        vzi = vz[i]
        idi = vol[i]
        pdi = pd[i]
        mui = mu[i]
        bi = body[i]
        si = shield[i]
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        ci = cells[i]
        near = wall_near[ci]
        cx, cy, cz = cell_coords(ci, dims)
        # interior of a body: every pair in the row below is masked
        touch = contact[i]
        for row in range(ROWS):
            a, b = neighbour_row(cell_start, cx, cy, cz, dims, row)
            if not touch:
                b = a
            for j in range(np.uint64(a), np.uint64(b)):
                d0 = xi - px[j]
                d1 = yi - py[j]
                d2 = zi - pz[j]
                r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                hr = max(h - r, 0.0)
                q = hr * ih
                # pressure: -(p_i/delta_i^2 + p_j/delta_j^2) grad W, repulsive along d
                # (q = 1 - r/h here)
                # inside one body only the share 1 - shield (a select, not a branch)
                keep = 1.0 if (bi < 0 or body[j] != bi) else 1.0 - min(si, shield[j])
                fp = (pdi + pd[j]) * cw * q * q * q * keep
                # viscosity: mu_ij V_i V_j (v_j - v_i) lap W_visc
                fv = pair_coefficient(mui, mu[j], idi, vol[j]) * clap * hr * keep
                f0 += fp * d0 + fv * (vx[j] - vxi)
                f1 += fp * d1 + fv * (vy[j] - vyi)
                f2 += fp * d2 + fv * (vz[j] - vzi)
            if not near:
                continue
            a, b = neighbour_row(bcell_start, cx, cy, cz, dims, row)
            for j in range(np.uint64(a), np.uint64(b)):
                d0 = xi - bpx[j]
                d1 = yi - bpy[j]
                d2 = zi - bpz[j]
                r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                hr = max(h - r, 0.0)
                q = hr * ih
                # wall particles carry their own pressure; walls rest, so v_b = 0
                fp = (pdi + bpd[j]) * cw * q * q * q
                fv = wall_coefficient(wall_friction, mui, v0, idi) * clap * hr
                f0 += fp * d0 - fv * vxi
                f1 += fp * d1 - fv * vyi
                f2 += fp * d2 - fv * vzi
        im = 1.0 / mass[i]
        acc[0, i] = f0 * im + gravity[0]
        acc[1, i] = f1 * im + gravity[1]
        acc[2, i] = f2 * im + gravity[2]
