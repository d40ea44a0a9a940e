"""Liquid surfaces: their own influence radius (no particle-row ridges), the union with
the solids' surface, vertex normals and velocity on the mesh.

The ridge measure (surface_helpers.ridge_height) is the RMS height of the upward
surface at wavelengths of 1 to 4 particle spacings, where the dam break's surface showed
its ridges (measured on the full-scale demo frame at t = 0.67 s: docs/surfaces.md).
"""

import numpy as np
import pytest

from sphpipe.phases import Phase
from sphpipe.surface.mesh import LIQUID_R, SurfaceParams, reconstruct

from surface_helpers import S, box_sites, shell_sphere, components, edge_report, ridge_height
from test_surface import flat_offset


def _jittered_layer(amplitude=0.2, seed=1):
    """A 28 x 28 x 5 lattice layer with every particle moved by up to ``amplitude``
    spacings along each axis (uniform, seeded): the disorder of a flowing liquid, whose
    particles have left the lattice they started on."""
    rng = np.random.default_rng(seed)
    sites = box_sites((0, 0, 0), (28, 28, 5)).astype(float)
    return (sites + rng.uniform(-amplitude, amplitude, sites.shape)) * S


def test_liquid_radius_puts_a_flat_surface_half_a_spacing_out():
    """LIQUID_R was bisected so that with i_r = 3 s a flat lattice's surface lies
    d* = 0.50 s above its top layer, as the solids' R does with 2 s (tolerance 0.02 s:
    the rays' spread is below 0.05 s)."""
    p = SurfaceParams.from_spacing(S)
    ir, radius = p.liquid()
    assert (ir, radius) == pytest.approx((3.0 * S, LIQUID_R * S))
    d = flat_offset(SurfaceParams(influence_radius=ir, radius=radius, grid_spacing=0.5 * S))
    assert abs(d.mean() - 0.5) < 0.02, d


def _tilted_layer(degrees=15.0):
    """A lattice turned by ``degrees`` about y and cut by the planes z = -0.5 s and
    4.3 s: the top surface crosses the particle rows at a shallow angle, the rows ending
    in steps one spacing high every s / tan(15 deg) = 3.7 s (the corduroy of a flowing
    liquid's rows, on a perfect lattice)."""
    th = np.radians(degrees)
    idx = np.array(np.meshgrid(np.arange(-8, 40), np.arange(0, 28), np.arange(-12, 12),
                               indexing="ij")).reshape(3, -1).T.astype(float)
    x = idx[:, 0] * np.cos(th) - idx[:, 2] * np.sin(th)
    z = idx[:, 0] * np.sin(th) + idx[:, 2] * np.cos(th)
    pts = np.c_[x, idx[:, 1], z]
    keep = (pts[:, 2] < 4.3) & (pts[:, 2] > -0.5) & (pts[:, 0] > 0) & (pts[:, 0] < 28)
    return pts[keep] * S


# case: (particles, bound in spacings); measured with i_r = 2 s for every particle (the
# old default) and with the liquid defaults: jittered 0.056 / 0.020 s, tilted 0.176 /
# 0.094 s. Each bound fails the old defaults by a third at least and passes the new.
RIDGE_CASES = {"jittered": (_jittered_layer, 0.035), "tilted": (_tilted_layer, 0.13)}


@pytest.mark.parametrize("case", list(RIDGE_CASES))
def test_a_liquid_layer_shows_no_particle_row_ridges(case):
    """Ridges: the band 1..4 s of the top surface's height, over the layer's middle 16 s
    square (6 s from the sides, beyond every influence radius), on a disordered layer
    (jittered) and on rows meeting the surface at 15 degrees (tilted)."""
    make, bound = RIDGE_CASES[case]
    pos = make()
    liquid = {"phase": np.full(len(pos), Phase.LIQUID, np.int8)}
    window = (np.array([6 * S, 6 * S]), 16 * S)
    as_solid = ridge_height(reconstruct(pos, SurfaceParams.from_spacing(S)), S, *window)
    as_liquid = ridge_height(reconstruct(pos, SurfaceParams.from_spacing(S), liquid), S, *window)
    print(f"\n{case} ridges (RMS of 1..4 s wavelengths): i_r = 2 s {as_solid:.4f} s, "
          f"liquid defaults {as_liquid:.4f} s (bound {bound} s)")
    assert as_solid > bound, "the case no longer shows the ridges it is meant to measure"
    assert as_liquid < bound


def test_all_liquid_or_all_solid_is_the_one_field_of_its_radius():
    """The seam: a mask of only solids gives the surface of the solid i_r and R, only
    liquids that of the liquid ones, node for node (same lattice origin)."""
    sites = box_sites((0, 0, 0), (6, 5, 4)) * S
    p = SurfaceParams.from_spacing(S)
    ir, radius = p.liquid()
    for code, single in ((Phase.ELASTIC, SurfaceParams(influence_radius=p.influence_radius,
                                                       radius=p.radius, grid_spacing=p.grid_spacing,
                                                       liquid_influence_radius=ir)),
                         (Phase.LIQUID, SurfaceParams(influence_radius=ir, radius=radius,
                                                      grid_spacing=p.grid_spacing))):
        phase = np.full(len(sites), code, np.int8)
        got = reconstruct(sites, p, {"phase": phase})
        want = reconstruct(sites, single)
        assert np.array_equal(got.faces, want.faces)
        np.testing.assert_allclose(got.vertices, want.vertices, rtol=0, atol=1e-12)


def test_a_solid_block_in_a_liquid_pool_is_one_closed_surface_around_both():
    """Smooth union of the two fields: a solid block standing in a liquid layer that touches it
    gives one closed, consistently wound surface; where the block stands above the
    liquid the surface is the solid's (its top within 0.05 s of the flat offset 0.5 s)."""
    pool = box_sites((0, 0, 0), (16, 16, 3))
    pool = pool[~((pool[:, 0] >= 5) & (pool[:, 0] < 11) & (pool[:, 1] >= 5) & (pool[:, 1] < 11))]
    block = box_sites((5, 5, 0), (11, 11, 8))
    sites = np.r_[pool, block] * S
    phase = np.r_[np.full(len(pool), Phase.LIQUID), np.full(len(block), Phase.RIGID)].astype(np.int8)
    mesh = reconstruct(sites, SurfaceParams.from_spacing(S), {"phase": phase})
    counts, consistent = edge_report(mesh.faces)
    assert np.all(counts == 2) and consistent and components(mesh)[0] == 1
    v = mesh.vertices / S
    top = (np.abs(v[:, 0] - 7.5) < 1.5) & (np.abs(v[:, 1] - 7.5) < 1.5) & (v[:, 2] > 7)
    assert top.sum() > 10
    assert np.abs(v[top, 2] - 7.5).max() < 0.05


def test_vertex_normals_are_unit_and_point_out_of_a_sphere():
    """On a sphere of radius 6.5 s sampled in shells (no lattice staircase) the normals
    are unit vectors within 10 degrees of the radial direction, 3 degrees on average
    (measured: 7.5 and 2.2; the shells' own bumps and marching cubes' facets)."""
    mesh = reconstruct(shell_sphere(6.5) * S, SurfaceParams.from_spacing(S))
    n = mesh.point_data["normals"]
    assert n.shape == mesh.vertices.shape and n.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    radial = mesh.vertices / np.linalg.norm(mesh.vertices, axis=1, keepdims=True)
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n, radial), -1, 1)))
    print(f"\nnormals vs radial: largest {angle.max():.1f} deg, mean {angle.mean():.2f} deg")
    assert angle.max() < 10.0 and angle.mean() < 3.0


def test_velocity_reaches_the_vertices_as_a_kernel_weighted_mean():
    """A uniform velocity is the same at every vertex (a weighted mean of equal values);
    a field that is one value per half comes out between the two, and on the far side
    of each half its own (within 1e-6 m/s)."""
    sites = box_sites((0, 0, 0), (12, 5, 4)) * S
    u = np.where(sites[:, :1] < 6 * S, [[1.0, -2.0, 0.5]], [[3.0, 0.0, -1.0]]).astype(np.float32)
    mesh = reconstruct(sites, SurfaceParams.from_spacing(S),
                       {"velocity": np.tile(np.float32([1.5, -0.25, 2.0]), (len(sites), 1))})
    np.testing.assert_allclose(mesh.point_data["velocity"] - [1.5, -0.25, 2.0], 0.0, atol=1e-6)
    mesh = reconstruct(sites, SurfaceParams.from_spacing(S), {"velocity": u})
    vel, x = mesh.point_data["velocity"], mesh.vertices[:, 0]
    assert vel.shape == (len(x), 3) and vel.dtype == np.float32
    lo, hi = np.min(u, axis=0), np.max(u, axis=0)
    assert np.all(vel >= lo - 1e-6) and np.all(vel <= hi + 1e-6)
    np.testing.assert_allclose(vel[x < 2 * S] - [1.0, -2.0, 0.5], 0.0, atol=1e-6)
    np.testing.assert_allclose(vel[x > 9 * S] - [3.0, 0.0, -1.0], 0.0, atol=1e-6)
