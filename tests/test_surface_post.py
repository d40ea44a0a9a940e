"""Optional mesh clean-up (surface/post.py): Taubin smoothing (trimesh) and quadric
decimation (fast-simplification), measured on the lattice sphere of test_surface."""

import math

import numpy as np
import pytest

from sphpipe.surface.mesh import SurfaceParams, reconstruct
from surface_helpers import S, ball_sites, components, edge_report, signed_volume

C = np.array([0.3, 0.1, 0.2])


@pytest.fixture(scope="module")
def sphere_sites():
    return (ball_sites(7.0, C) - C) * S


def _area(v, f):
    t = v[f]
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum()


def _isoperimetric(v, f):
    """36 pi V^2 / A^3: 1 for a sphere, smaller for anything rougher (isoperimetric
    inequality)."""
    return 36.0 * math.pi * signed_volume(v, f) ** 2 / _area(v, f) ** 3


def test_taubin_smoothing_rounds_the_staircase_and_keeps_the_volume(sphere_sites):
    raw = reconstruct(sphere_sites, SurfaceParams.from_spacing(S))
    smooth = reconstruct(sphere_sites, SurfaceParams.from_spacing(S, smooth_iterations=10))
    np.testing.assert_array_equal(raw.faces, smooth.faces)  # vertices move, topology stays
    q0, q1 = _isoperimetric(raw.vertices, raw.faces), _isoperimetric(smooth.vertices, smooth.faces)
    v0, v1 = signed_volume(raw.vertices, raw.faces), signed_volume(smooth.vertices, smooth.faces)
    print(f"\nisoperimetric ratio {q0:.4f} -> {q1:.4f}; volume {v1 / v0 - 1:+.2%}")
    # measured 0.902 -> 0.920 (10 iterations): a fifth of the gap to a sphere; the rest is
    # the lattice staircase, which is too coarse for a local filter
    assert q1 > q0 + 0.1 * (1.0 - q0), "smoothing should take a tenth of the roughness at least"
    # Taubin's lambda|mu filter is designed not to shrink (plain Laplacian shrinks ~r/N)
    assert abs(v1 / v0 - 1.0) < 0.01


def test_decimation_halves_the_triangles_and_keeps_shape_and_attributes(sphere_sites):
    temp = (300.0 + 10.0 * sphere_sites[:, 0] / S).astype(np.float32)
    # an integer attribute (not "phase", which would give the halves different fields)
    half = (sphere_sites[:, 2] > 0).astype(np.int32)
    attrs = {"temperature": temp, "object_id": half}
    raw = reconstruct(sphere_sites, SurfaceParams.from_spacing(S), attrs)
    dec = reconstruct(sphere_sites, SurfaceParams.from_spacing(S, decimate=0.5), attrs)
    ratio = len(dec.faces) / len(raw.faces)
    vol = signed_volume(dec.vertices, dec.faces) / signed_volume(raw.vertices, raw.faces)
    print(f"\ndecimate 0.5: {len(raw.faces)} -> {len(dec.faces)} triangles ({ratio:.3f}), "
          f"volume {vol - 1:+.2%}")
    assert 0.45 < ratio < 0.55
    assert abs(vol - 1.0) < 0.01
    counts, consistent = edge_report(dec.faces)
    assert np.all(counts == 2) and consistent and components(dec)[0] == 1
    # attributes were interpolated again onto the new vertices
    for name in attrs:
        assert len(dec.point_data[name]) == len(dec.vertices)
    t = dec.point_data["temperature"]
    assert temp.min() - 1e-3 <= t.min() and t.max() <= temp.max() + 1e-3
    # temperature grows with x by 10 K per spacing: the vertices must follow it
    fit = np.polyfit(dec.vertices[:, 0] / S, t, 1)[0]
    assert 8.0 < fit < 12.0, fit
    assert set(np.unique(dec.point_data["object_id"])) == {0, 1}


@pytest.mark.parametrize("bad", [dict(decimate=1.0), dict(decimate=-0.1),
                                 dict(smooth_iterations=-1), dict(radius=0.0)])
def test_invalid_parameters_are_refused(bad):
    with pytest.raises(ValueError):
        SurfaceParams.from_spacing(S, **bad)
