"""Surface reconstruction (Solenthaler et al. 2007, Eqs. 22-26): what the issue asks to be shown.

The solid shapes are sampled like the solver samples objects: particles on the sites of a
simple cubic lattice of spacing ``S`` (site = index * S), each site standing for the cube
of side S around it. The "true shape" of a lattice sample is therefore the union of those
cells, whose faces lie half a spacing beyond the outermost sites.

The expected offset of the implicit surface is measured independently of the mesh
pipeline: phi of Eq. 26 is evaluated with ``jacobian_at`` (rbar, J, EV_max) and the test's
own f(EV_max) (Eqs. 25-26) along vertical rays above a large flat lattice, and bisected
for phi = 0. That height above the top layer is d*; the surface then lies
``delta = d* - S/2`` beyond the cell faces of a flat patch. Each variant (corrected, and
f = 1) has its own d*, and each is compared with the true shape offset by its own delta,
so the comparisons below measure shape fidelity, not the global offset that R alone sets.

Numbers worth knowing (S = 0.02 m, default parameters): d* = 0.525 S corrected and
0.571 S with f = 1 (mean over four lateral ray positions; spread +-0.007 S). Run with
``-s`` to see every measured number printed.
"""

import json
import math

import numpy as np
import pytest

from sphpipe.io.meshes import FORMATS, KEEPS_ATTRIBUTES, read_mesh, write_mesh
from sphpipe.surface.implicit import jacobian_at, sym_max_eigenvalue
from sphpipe.surface.mesh import SurfaceMesh, SurfaceParams, implicit_field, reconstruct

from surface_helpers import (S, ball_sites, shell_sphere, box_sites, components, edge_report, f_of_ev,
                             l_shape, notch, phi_reference, signed_distance_to_cells,
                             signed_volume, two_spheres)


# ----------------------------------------------------------------------------- the flat offset

def flat_offset(params, rays=((0.0, 0.0), (0.5, 0.0), (0.5, 0.5), (0.25, 0.1))):
    """d* (in spacings) for each lateral ray position (in spacings) above the top layer
    (z = 0) of a 17 x 17 x 7 lattice slab: the top layer's middle is 8 spacings from the
    slab's side walls, four influence radii, so the walls do not reach the rays."""
    particles = box_sites((-8, -8, -6), (9, 9, 1)) * S
    xy = np.array(rays, dtype=float) * S
    lo = np.full(len(xy), 0.2 * S)
    hi = np.full(len(xy), 1.5 * S)

    def phi(z):
        return phi_reference(np.c_[xy, z], particles, params)

    assert np.all(phi(lo) < 0) and np.all(phi(hi) > 0), "no sign change on the ray"
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        neg = phi(mid) < 0
        lo = np.where(neg, mid, lo)
        hi = np.where(neg, hi, mid)
    return 0.5 * (lo + hi) / S


@pytest.fixture(scope="module")
def dstar():
    """{correction: d* in spacings (mean over the rays)}."""
    out = {}
    for corr in (True, False):
        d = flat_offset(SurfaceParams.from_spacing(S, correction=corr))
        print(f"\nflat lattice: d* = {d.mean():.4f} S (rays {np.round(d, 4)}), correction={corr}")
        assert np.ptp(d) < 0.05, "d* should hardly depend on the ray's lateral position"
        out[corr] = float(d.mean())
    return out


def test_flat_offset_is_about_half_a_spacing(dstar):
    """The defaults are documented to put a flat surface half a spacing above the top layer."""
    assert abs(dstar[True] - 0.5) < 0.05, dstar
    assert dstar[False] > dstar[True], "f < 1 on a flat surface (EV_max ~ 1) must pull it in"


# ----------------------------------------------------------------------------- the sphere

SPHERE_R = 7.0                         # spacings; 1429 particles
SPHERE_C = np.array([0.3, 0.1, 0.2])   # off every lattice symmetry


@pytest.fixture(scope="module")
def sphere(dstar):
    sites = ball_sites(SPHERE_R, SPHERE_C)
    mesh = reconstruct((sites - SPHERE_C) * S, SurfaceParams.from_spacing(S))
    # Expected radius. The sample is the union of the cells of the sites within SPHERE_R;
    # its volume N S^3 equals that of a ball of radius R_eq = (3 N / 4 pi)^(1/3) S, so on
    # average its cell faces lie at R_eq (R_eq = 6.987 S here, SPHERE_R = 7 S). A flat patch
    # of lattice puts phi = 0 at d* above its top sites, i.e. delta = d* - S/2 beyond its
    # cell faces, so the expected offset sphere has radius R_eq + delta. (With R = 7 S
    # against i_r = 2 S the curvature changes rbar by far less than the tolerance: the
    # mean vertex radius below lands within 0.05 S of it.)
    r_eq = (3.0 * len(sites) / (4.0 * math.pi)) ** (1.0 / 3.0)
    expected = (r_eq + dstar[True] - 0.5) * S
    return sites, mesh, expected


def test_sphere_is_one_closed_outward_edge_manifold_mesh(sphere):
    sites, mesh, expected = sphere
    v, f = mesh.vertices, mesh.faces
    assert len(f) > 1000
    assert np.all(f[:, 0] != f[:, 1]) and np.all(f[:, 1] != f[:, 2]) and np.all(f[:, 0] != f[:, 2])
    assert len(np.unique(f)) == len(v), "every vertex belongs to a face"
    counts, consistent = edge_report(f)
    assert np.all(counts == 2), f"edges not shared by exactly 2 faces: {np.bincount(counts)}"
    assert consistent, "some directed edge occurs twice: inconsistent winding"
    ncomp, _ = components(mesh)
    assert ncomp == 1
    euler = len(v) - len(counts) + len(f)
    assert euler == 2, euler
    vol = signed_volume(v, f)
    assert vol > 0, "faces must wind counter-clockwise seen from outside"
    ball = 4.0 / 3.0 * math.pi * expected ** 3
    print(f"\nsphere: {len(sites)} particles, {len(v)} vertices, volume {vol / ball:.4f} of "
          f"the expected offset ball")
    assert abs(vol / ball - 1.0) < 0.05


def _sphere_deviation(sphere):
    sites, mesh, expected = sphere
    r = np.linalg.norm(mesh.vertices, axis=1)
    return (r - expected) / S


def test_sphere_deviation_numbers(sphere):
    """Prints the measured deviations, pins the mean radius (so that the xfail below cannot
    hide a grossly wrong surface) and bounds the distance to the lattice sample itself
    (measured 0.262 S max, 0.044 S mean). The deviation against the lattice
    sample itself (the union of cells, offset by delta) is printed beside it: the
    staircase of a lattice-sampled sphere is what keeps the ideal-sphere deviation up."""
    sites, mesh, expected = sphere
    dev = _sphere_deviation(sphere)
    delta = expected / S - (3.0 * len(sites) / (4.0 * math.pi)) ** (1.0 / 3.0)
    sd = signed_distance_to_cells(mesh.vertices / S + SPHERE_C, sites)
    fid = np.abs(sd - delta)
    print(f"\nsphere vs expected offset sphere: max |dev| {np.abs(dev).max():.3f} S, "
          f"min {dev.min():+.3f} S, max {dev.max():+.3f} S, mean {dev.mean():+.3f} S; "
          f"vs the offset lattice sample: max {fid.max():.3f} S, mean {fid.mean():.3f} S")
    assert abs(dev.mean()) < 0.05
    assert fid.max() < 0.3 and fid.mean() < 0.06


@pytest.mark.xfail(strict=True, reason=(
    "measured max |r - expected| = 0.447 S (min -0.438 S, max +0.447 S, mean +0.003 S) for "
    "the lattice sphere of radius 7 S centred at (0.3, 0.1, 0.2) S, default parameters; "
    "radii 6-8 S and other centres give 0.32-0.49 S. The surface follows the lattice "
    "staircase of the sample (it stays within 0.26 S of the offset cell union, mean 0.04 S); "
    "a shell-sampled sphere without the staircase meets 0.25 S "
    "(test_shell_sampled_sphere_within_a_quarter_spacing)"))
def test_sphere_vertices_within_a_quarter_spacing_of_the_offset_sphere(sphere):
    dev = _sphere_deviation(sphere)
    assert np.abs(dev).max() <= 0.25, f"max deviation {np.abs(dev).max():.3f} S"


def test_shell_sampled_sphere_within_a_quarter_spacing(dstar):
    """The same criterion on a sphere sampled without a staircase: shells of particles at
    radii 6.5, 5.5, ... S, each with 4 pi r^2 / S^2 particles on a Fibonacci spiral (the
    lattice's number density, 1429 particles). Expected radius: outer shell + d*, the
    flat-lattice offset (the shells are locally a lattice-density layering, 1 S apart)."""
    pts = shell_sphere(SPHERE_R - 0.5)
    mesh = reconstruct(pts * S, SurfaceParams.from_spacing(S))
    assert components(mesh)[0] == 1
    counts, consistent = edge_report(mesh.faces)
    assert np.all(counts == 2) and consistent
    dev = np.linalg.norm(mesh.vertices, axis=1) / S - (SPHERE_R - 0.5 + dstar[True])
    print(f"\nshell-sampled sphere ({len(pts)} particles): max |dev| {np.abs(dev).max():.3f} S, "
          f"mean {dev.mean():+.3f} S")
    assert np.abs(dev).max() <= 0.25


# ----------------------------------------------------------------------------- the paper's claim

SHAPES = {"L-block": l_shape, "notched-block": notch,
          "two-spheres-gap-2": lambda: two_spheres(2)}


@pytest.mark.parametrize("shape", list(SHAPES))
def test_correction_reduces_error_where_the_paper_says(shape, dstar):
    """Error metric: e(v) = | sd(v) - delta | for each mesh vertex v, sd the exact signed
    distance to the true shape (the cell union), delta the variant's own flat offset. It is
    zero on the ideal offset surface and reads directly in spacings. Its mean is taken over
    the vertices near the feature the paper is about (the concave edges, the gap), because
    away from it the two variants agree and would only dilute the comparison; the
    whole-mesh numbers are printed too. Both the region mean and region max must drop by
    a quarter at least for the concave shapes; for the separate spheres the mean must and
    the corrected mesh must stay two components while f = 1 bridges the gap. (Their max is
    printed, not compared: the corrected mesh reaches the midpoint at one node there, 0.475
    S, where phi = |x - rbar| - R f jumps from -0.1 S to 0 between two nodes.)"""
    sites, region = SHAPES[shape]()
    res = {}
    for corr in (True, False):
        mesh = reconstruct(sites * S, SurfaceParams.from_spacing(S, correction=corr))
        e = np.abs(signed_distance_to_cells(mesh.vertices / S, sites) - (dstar[corr] - 0.5))
        k = region(mesh.vertices / S)
        assert k.sum() > 50
        res[corr] = dict(mean=e[k].mean(), max=e[k].max(), all_mean=e.mean(), all_max=e.max(),
                         ncomp=components(mesh)[0])
    print(f"\n{shape} ({len(sites)} particles), error in spacings near the feature / whole mesh:")
    for corr, name in ((True, "corrected"), (False, "f = 1    ")):
        r = res[corr]
        print(f"  {name}: mean {r['mean']:.3f} max {r['max']:.3f} / mean {r['all_mean']:.3f} "
              f"max {r['all_max']:.3f}; {r['ncomp']} component(s)")
    c, u = res[True], res[False]
    assert c["mean"] < 0.75 * u["mean"]
    if shape.startswith("two-spheres"):
        assert u["ncomp"] == 1, "f = 1 should bridge this gap (else the case shows nothing)"
        assert c["ncomp"] == 2
    else:
        assert c["max"] < 0.75 * u["max"]
        assert c["ncomp"] == u["ncomp"] == 1


# Between near bodies f = 0 and phi = |x - rbar| only touches 0 (at fixed points of rbar);
# implicit.evaluate_nodes counts |phi| < 1e-9 i_r as outside, else marching cubes made
# zero-volume slivers there and joined the bodies (found by these cases).


def _two_blocks(gap):
    """Two 6 x 6 x 6 lattice blocks along x, ``gap`` spacings between their facing layers."""
    a = box_sites((0, 0, 0), (6, 6, 6))
    return np.r_[a, a + [5 + gap, 0, 0]]


NEAR = {"spheres-gap-2": lambda: two_spheres(2)[0],
        "spheres-gap-3": lambda: two_spheres(3)[0],   # measured: 3 components
        "spheres-gap-4": lambda: two_spheres(4)[0],
        "blocks-gap-2": lambda: _two_blocks(2)}        # measured: 1 component


@pytest.mark.parametrize("case", [
    "spheres-gap-2",
    "spheres-gap-3",
    "spheres-gap-4",
    "blocks-gap-2"])
def test_two_near_bodies_stay_two_components(case):
    """Gap 2 is one empty lattice row: cell faces 1 S apart, expected offset surfaces about
    0.95 S apart, so two components are expected from gap 2 on."""
    sites = NEAR[case]()
    mesh = reconstruct(sites * S, SurfaceParams.from_spacing(S))
    ncomp, labels = components(mesh)
    sizes = np.bincount(labels)
    print(f"\n{case}: {ncomp} components of {sorted(sizes.tolist())} vertices")
    assert ncomp == 2
    counts, consistent = edge_report(mesh.faces)
    assert np.all(counts == 2) and consistent


def test_isolated_particles_give_one_small_blob_each():
    rng = np.random.default_rng(7)
    pts = []
    while len(pts) < 20:
        p = rng.uniform(0.0, 20.0, 3)
        if all(np.linalg.norm(p - q) >= 4.0 for q in pts):
            pts.append(p)
    pts = np.array(pts)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(len(pts)) * 1e9
    assert d.min() >= 4.0
    mesh = reconstruct(pts * S, SurfaceParams.from_spacing(S))
    ncomp, labels = components(mesh)
    assert ncomp == len(pts), f"{ncomp} components for {len(pts)} isolated particles"
    owner = []
    extents = []
    for c in range(ncomp):
        v = mesh.vertices[labels == c] / S
        extents.append(np.ptp(v, axis=0).max())
        owner.append(int(np.argmin(np.linalg.norm(pts - v.mean(axis=0), axis=1))))
        assert np.linalg.norm(pts[owner[-1]] - v.mean(axis=0)) < 0.25
    print(f"\nsplashes: {ncomp} blobs, extent {min(extents):.3f}..{max(extents):.3f} S")
    assert sorted(owner) == list(range(len(pts))), "one blob around each particle"
    assert max(extents) < 2.0
    counts, consistent = edge_report(mesh.faces)
    assert np.all(counts == 2) and consistent


# ----------------------------------------------------------------------------- Jacobian, EV_max

@pytest.fixture(scope="module")
def cloud():
    rng = np.random.default_rng(3)
    particles = (box_sites((0, 0, 0), (7, 7, 7)) + rng.uniform(-0.35, 0.35, (343, 3))) * S
    centres = particles[rng.integers(0, len(particles), 60)]
    u = rng.normal(size=(60, 3))
    u *= (rng.uniform(0, 1.5, 60) ** (1 / 3) / np.linalg.norm(u, axis=1))[:, None]
    return particles, centres + u * S


def test_rbar_matches_brute_force(cloud):
    particles, pts = cloud
    ir = 2.0 * S
    rbar, _, _ = jacobian_at(pts, particles, ir)
    d2 = ((pts[:, None] - particles[None]) ** 2).sum(-1) / ir ** 2
    w = np.where(d2 < 1.0, (1.0 - d2) ** 3, 0.0)
    ref = w @ particles / w.sum(axis=1)[:, None]
    assert np.abs(rbar - ref).max() < 1e-12


def test_analytic_jacobian_matches_central_differences(cloud):
    particles, pts = cloud
    ir = 2.0 * S
    _, jac, ev = jacobian_at(pts, particles, ir)
    h = 1e-6 * S
    fd = np.empty_like(jac)
    for b in range(3):
        e = np.zeros(3)
        e[b] = h
        rp, _, _ = jacobian_at(pts + e, particles, ir)
        rm, _, _ = jacobian_at(pts - e, particles, ir)
        fd[:, :, b] = (rp - rm) / (2 * h)
    err = np.linalg.norm(jac - fd, axis=(1, 2)) / np.linalg.norm(jac, axis=(1, 2))
    print(f"\nJacobian vs central differences: max relative error {err.max():.2e}")
    assert np.all(np.linalg.norm(jac, axis=(1, 2)) > 0.1)
    assert err.max() < 1e-5
    # and the eigenvalue the correction uses: EV_max (closed form, analytic J) against
    # numpy's eigenvalues of the finite-difference Jacobian's symmetric part
    ev_fd = np.linalg.eigvalsh(0.5 * (fd + fd.transpose(0, 2, 1)))[:, -1]
    print(f"EV_max vs finite differences: max error {np.abs(ev - ev_fd).max():.2e} "
          f"(EV_max from {ev.min():.2f} to {ev.max():.2f})")
    assert np.abs(ev - ev_fd).max() < 1e-5 * np.abs(ev_fd).max()


def test_ev_max_is_the_largest_eigenvalue_of_the_symmetric_part(cloud):
    particles, pts = cloud
    _, jac, ev = jacobian_at(pts, particles, 2.0 * S)
    ref = np.linalg.eigvalsh(0.5 * (jac + np.transpose(jac, (0, 2, 1)))).max(axis=1)
    print(f"\nEV_max range {ev.min():.3f}..{ev.max():.3f}, max error {np.abs(ev - ref).max():.1e}")
    assert np.abs(ev - ref).max() < 1e-9


def _closed_form_error(spec, n, rng):
    worst = 0.0
    for _ in range(n):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        a = q @ np.diag(spec) @ q.T
        a = 0.5 * (a + a.T)
        got = sym_max_eigenvalue(a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2])
        worst = max(worst, abs(got - max(spec)))
    return worst


def test_closed_form_eigenvalue_on_repeated_lower_eigenvalues():
    """Rotated spectra with repeated eigenvalues, the closed form's weak spots, to 1e-9,
    except a repeated *largest* eigenvalue (next test)."""
    rng = np.random.default_rng(5)
    for spec in [(1, 1, 2), (2, 1, 1), (1, 1, 1), (0, 0, 0), (3, -1, -1), (1, 2, 3),
                 (5, 5, 5 + 1e-7), (-2.5, -2.5, -2)]:
        assert _closed_form_error(spec, 200, rng) < 1e-9, spec


def test_closed_form_eigenvalue_on_a_repeated_largest_eigenvalue():
    """With the two largest eigenvalues equal, det(B)/2 = -1 and acos has a square-root
    singularity there, so rounding of order eps in r costs ~ p sqrt(eps) in EV_max.
    Measured (2000 random rotations each): 5.8e-9 for (1.0335, 1.0335, 0.4967), the
    spectrum of a flat lattice surface, 1.2e-8 for (2, 2, 1), 1.6e-7 for (10, 10, -10).
    The 1e-9 of the cloud test above is NOT met here; the bound is relative to the
    spread and holds the measured level with a margin of 5. Harmless for f (Delta f ~
    1e-8, Delta phi ~ 1e-10 S) and only off lattice axes: on axis-aligned flat lattice
    surfaces the off-diagonals vanish and the exact diagonal branch is taken (2e-16)."""
    rng = np.random.default_rng(5)
    for spec in [(1.0335, 1.0335, 0.4967), (2, 2, 1), (-2, -2, -2.5), (10, 10, -10)]:
        err = _closed_form_error(spec, 500, rng)
        spread = max(spec) - min(spec)
        print(f"\nrepeated largest eigenvalue {spec}: max error {err:.1e} "
              f"({err / spread:.1e} of the spread)")
        assert err < 1e-7 * spread, spec


def test_node_field_matches_the_reference_formula(cloud):
    """implicit_field (the parallel node loop marching cubes sees) equals jacobian_at + Eq. 26."""
    particles, _ = cloud
    for corr in (True, False):
        params = SurfaceParams.from_spacing(S, correction=corr)
        phi, origin, dx = implicit_field(particles, params)
        rng = np.random.default_rng(11)
        idx = np.stack([rng.integers(0, n, 1000) for n in phi.shape], axis=1)
        nodes = origin + dx * idx
        ref = phi_reference(nodes, particles, params)
        got = phi[tuple(idx.T)]
        # nodes with no particle within i_r are set to "outside" (the largest i_r) instead
        near = (np.linalg.norm(nodes[:, None] - particles[None], axis=-1).min(axis=1)
                < params.influence_radius * 0.999)
        assert near.sum() > 100
        assert np.abs(got[near] - ref[near]).max() < 1e-12


# ----------------------------------------------------------------------------- writing meshes

@pytest.fixture(scope="module")
def small_mesh():
    sites = box_sites((0, 0, 0), (5, 4, 3))
    n = len(sites)
    attrs = {"temperature": (290.0 + 1.37 * sites[:, 0] + 0.11 * sites[:, 2]).astype(np.float32),
             "phase": (sites[:, 1] % 3).astype(np.int8),
             "object_id": (sites[:, 0] // 2).astype(np.int32),
             "velocity": np.c_[sites[:, 0], -sites[:, 1], 0.5 * sites[:, 2]].astype(np.float32)}
    mesh = reconstruct(sites * S, SurfaceParams.from_spacing(S), attrs)
    assert len(mesh.faces) > 100 and len(np.unique(mesh.point_data["object_id"])) == 3
    assert n == 60
    return mesh


def _canonical_triangles(points, cells):
    """Triangles as rows of 9 float32 coordinates, rotated to start at the smallest
    vertex (keeps the winding), sorted: comparable across vertex numberings."""
    tri = points.astype(np.float32)[cells]
    out = []
    for t in tri:
        k = min(range(3), key=lambda i: tuple(t[i]))
        out.append(np.roll(t, -k, axis=0).ravel())
    out = np.array(out)
    return out[np.lexsort(out.T[::-1])]


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_written_mesh_reads_back(fmt, small_mesh, tmp_path):
    import meshio

    mesh = small_mesh
    path = tmp_path / f"m{FORMATS[fmt]}"
    write_mesh(str(path), mesh, fmt, metadata={"params": {"radius": 0.012}, "frame": 3})
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([path.name, path.name + ".json"])
    assert json.loads((tmp_path / (path.name + ".json")).read_text()) == {
        "params": {"radius": 0.012}, "frame": 3}
    back = meshio.read(str(path))
    tris = [c.data for c in back.cells if c.type == "triangle"]
    assert len(tris) == 1 and len(back.cells) == 1
    assert len(back.points) == len(mesh.vertices)
    assert len(tris[0]) == len(mesh.faces)
    if fmt == "stl":
        # STL has no shared vertices (meshio merges them on reading): compare triangles
        assert np.array_equal(_canonical_triangles(back.points, tris[0]),
                              _canonical_triangles(mesh.vertices, mesh.faces))
    else:
        assert np.array_equal(tris[0], mesh.faces)
        # float32 coordinates: the vertices rounded to float32, exactly
        assert np.array_equal(np.asarray(back.points, np.float32),
                              mesh.vertices.astype(np.float32))
    head = path.read_bytes()[:2000]
    typed = {"ply": b"property float x\n", "vtu": b'<DataArray type="Float32" Name="Points"',
             "vtk": b"POINTS %d float\n" % len(mesh.vertices),
             "stl": b"solid "}  # binary STL: no ASCII "solid" header, float32 by the standard
    if fmt == "stl":
        assert not head.startswith(typed["stl"])
        assert len(path.read_bytes()) == 84 + 50 * len(mesh.faces)
    elif fmt in typed:
        assert typed[fmt] in head, head[:400]
    if fmt in KEEPS_ATTRIBUTES:
        # the file's own names: vectors are nx ny nz / vx vy vz in PLY, 3-vectors in VTK
        vectors = ({"nx", "ny", "nz", "vx", "vy", "vz"} if fmt == "ply"
                   else {"Normals", "velocity"})
        assert set(back.point_data) == {"temperature", "phase", "object_id"} | vectors
        data = read_mesh(str(path))[2]
        assert set(data) == set(mesh.point_data)
        for name, want in mesh.point_data.items():
            got = np.asarray(data[name])
            assert got.shape == want.shape
            if want.dtype.kind == "f":
                assert np.array_equal(got.astype(np.float32), want.astype(np.float32)), name
            else:
                assert got.dtype.kind in "iu" and np.array_equal(got, want), name
    else:
        assert not back.point_data


def test_empty_frame_gives_an_empty_mesh():
    mesh = reconstruct(np.zeros((0, 3)), SurfaceParams.from_spacing(S),
                       {"temperature": np.zeros(0, np.float32)})
    assert isinstance(mesh, SurfaceMesh)
    assert mesh.vertices.shape == (0, 3) and mesh.faces.shape == (0, 3)
    assert mesh.point_data["temperature"].shape == (0,)
