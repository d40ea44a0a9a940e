"""Sparse blocks (surface/blocks.py) against one dense grid: the same mesh, watertight seams.

The dense reference is ``implicit_field`` (phi on every node of the bounding box) meshed
by one scikit-image marching-cubes call. Both evaluate the same phi at the same nodes, so
the block mesh must have exactly the dense mesh's triangles (positions to float32
rounding, which is what skimage returns for the dense one). Small blocks (4 cells) put
many seams through every surface, so a seam that drops, doubles or fails to weld a
triangle shows up as a count mismatch or an open edge.
"""

import numpy as np
import pytest
from skimage.measure import marching_cubes

from sphpipe.surface.blocks import _tiles
from sphpipe.surface.mesh import SurfaceMesh, SurfaceParams, implicit_field, origin_of, surface_nodes
from surface_helpers import S, ball_sites, box_sites, components, edge_report


def _cases():
    rng = np.random.default_rng(5)
    a = ball_sites(4.0, (0.3, 0.1, 0.2))
    two = np.r_[a, a + [a[:, 0].max() - a[:, 0].min() + 2, 0, 0]]   # gap of one empty row
    jitter = box_sites((0, 0, 0), (9, 6, 5)) + rng.uniform(-0.3, 0.3, (270, 3))
    splashes = rng.uniform(0, 30, (40, 3))
    return {"ball": a * S, "two-balls-gap-2": two * S, "jittered-block": jitter * S,
            "splashes": splashes * S}


CASES = _cases()


def _canonical(v, f):
    """Sorted rows of the three vertices of every triangle (rotation kept: winding)."""
    tri = np.round(v[f] / (S / 2) * 2e4).astype(np.int64)  # 1/20000 node units
    rows = []
    for t in tri:
        k = min(range(3), key=lambda i: tuple(t[i]))
        rows.append(np.roll(t, -k, axis=0).ravel())
    rows = np.array(rows)
    return rows[np.lexsort(rows.T[::-1])]


@pytest.mark.parametrize("block", [4, 16])
@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("correction", [True, False])
def test_blocks_give_the_dense_grid_mesh(name, block, correction):
    p = CASES[name]
    params = SurfaceParams.from_spacing(S, correction=correction)
    v, f = surface_nodes(p, params, block=block)
    phi, origin, dx = implicit_field(p, params)
    np.testing.assert_allclose(origin, origin_of(p, params))
    dv, df, _, _ = marching_cubes(phi, 0.0, gradient_direction="descent",
                                  allow_degenerate=False)
    assert len(f) == len(df) and len(v) == len(dv), (len(f), len(df), len(v), len(dv))
    a = _canonical(v * dx, f)
    b = _canonical(dv.astype(np.float64) * dx, df)
    # float32 dense vertices vs float64 block vertices: 2e-5 node units of rounding at most
    assert np.abs(a - b).max() <= 2, np.abs(a - b).max()


@pytest.mark.parametrize("name", list(CASES))
def test_block_seams_are_closed_and_consistently_wound(name):
    """Every edge of the 4-cell-block mesh is shared by exactly two faces, in opposite
    directions; no vertex is unused (welding left no orphan copy)."""
    v, f = surface_nodes(CASES[name], SurfaceParams.from_spacing(S), block=4)
    counts, consistent = edge_report(f)
    assert np.all(counts == 2) and consistent
    assert len(np.unique(f)) == len(v)


def test_splashes_are_one_blob_each():
    """40 particles scattered over a 30-spacing cube, none within 2 i_r of another
    (checked): 40 separate closed blobs, whatever block they fall in."""
    p = CASES["splashes"]
    d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(len(p)) * 1e9
    far = d.min(axis=1) > 4 * S
    v, f = surface_nodes(p[far], SurfaceParams.from_spacing(S), block=4)
    assert components(SurfaceMesh(v, f, {}))[0] == far.sum() > 10


@pytest.mark.parametrize("count", [1, 2, 7, 8, 9, 26, 27, 28, 1000, 27000])
def test_tiling_holds_every_block_and_stays_small(count):
    """skimage returns float32 vertices: the tiling must keep coordinates below 512 nodes
    (rounding 3e-5 against the 5e-4 NODE_GAP margin) while fitting every block."""
    kx, ky, kz = _tiles(count)
    assert kx * ky * kz >= count
    assert max(kx, ky, kz) * 17 < 512


def test_a_cube_meshed_with_an_inner_vertex_stays_closed():
    """Lewiner's marching cubes resolves some ambiguous cubes with an extra vertex inside
    the cube, on no lattice edge (met on full-scale paper frames, where it stopped the
    reconstruction). The block mesh keeps that vertex where skimage put it: the same
    triangles as skimage on the dense array, every edge shared by two faces."""
    from sphpipe.surface.blocks import block_mesh

    phi = np.ones((1, 5, 5, 5))
    # an ambiguous cube found by a random search (skimage makes an inner vertex for it)
    phi[0, 2:4, 2:4, 2:4] = [[[-0.614, -0.39], [0.635, 0.404]],
                             [[-0.452, 0.901], [0.304, -0.661]]]
    dv, df, _, _ = marching_cubes(phi[0], 0.0, gradient_direction="descent",
                                  allow_degenerate=False)
    frac = np.sort(np.abs(dv - np.rint(dv)), axis=1)
    assert np.any(frac[:, 1] > 1e-3), "the case must make an inner vertex"
    v, f = block_mesh(phi, np.zeros((1, 3), dtype=np.int64), 0.0, block=4)
    assert len(v) == len(dv) and len(f) == len(df)
    a, b = _canonical(v * S / 2, f), _canonical(dv.astype(np.float64) * S / 2, df)
    assert np.abs(a - b).max() <= 2
    counts, consistent = edge_report(f)
    assert np.all(counts == 2) and consistent
