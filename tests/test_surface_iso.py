"""The surface's threshold ``iso`` (SurfaceParams.iso, reconstruct_file's ``iso``): the
surface is phi = iso, in metres like phi; raising it moves the surface outward. What a
changed iso does to meshes on disk: tests/test_reconstruct_cli.py."""

import numpy as np
import pytest

from sphpipe.surface.mesh import SurfaceParams, reconstruct
from surface_helpers import S, ball_sites, components, edge_report

BALL = ball_sites(6.0, (0.0, 0.0, 0.0)) * S  # the lattice sites within 6 spacings: 925


@pytest.fixture(scope="module")
def radii():
    """Mean vertex radius (in spacings) of the ball's surface at iso = -0.1, 0, +0.1 s,
    and the meshes."""
    assert len(BALL) == 925
    out = {}
    for iso in (-0.1, 0.0, 0.1):
        mesh = reconstruct(BALL, SurfaceParams.from_spacing(S, iso=iso * S))
        out[iso] = (np.linalg.norm(mesh.vertices, axis=1).mean() / S, mesh)
    return out


def test_raising_iso_moves_the_surface_outward(radii):
    # measured: 5.909, 6.059, 6.224 s: +0.165 s for iso +0.1 s, -0.151 s for -0.1 s (near
    # the surface rbar moves outward with x, so the surface moves by more than iso)
    r = {iso: v[0] for iso, v in radii.items()}
    print(f"\nmean radius at iso -0.1, 0, +0.1 s: {r[-0.1]:.3f}, {r[0.0]:.3f}, {r[0.1]:.3f} s")
    assert 0.13 < r[0.1] - r[0.0] < 0.20
    assert 0.13 < r[0.0] - r[-0.1] < 0.20


@pytest.mark.parametrize("iso", [-0.1, 0.1])
def test_a_shifted_surface_is_still_one_closed_mesh(radii, iso):
    mesh = radii[iso][1]
    counts, consistent = edge_report(mesh.faces)
    assert np.all(counts == 2) and consistent
    assert components(mesh)[0] == 1


@pytest.mark.parametrize("iso", [-0.012, -0.02, 0.028, 0.05, float("nan"), float("inf")])
def test_iso_outside_minus_r_to_ir_minus_r_is_refused(iso):
    # the defaults at S = 0.02 m: R = 0.012 m, i_r = 0.04 m (solid), 0.0164 and 0.06 m
    # (liquid): iso must lie in (-0.012, 0.028) m
    assert SurfaceParams.from_spacing(S).iso_range() == pytest.approx((-0.012, 0.028))
    with pytest.raises(ValueError) as e:
        SurfaceParams.from_spacing(S, iso=iso)
    assert str(e.value) == f"iso must be between -0.012 and 0.028 m (-R and i_r - R), got {iso}"


def test_iso_zero_is_the_default_and_recorded():
    assert SurfaceParams.from_spacing(S).iso == 0.0
    assert SurfaceParams.from_spacing(S, iso=0.005).as_dict()["iso"] == 0.005

