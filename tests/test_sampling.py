"""Lattice sampling of scene objects and the container walls (``sphpipe.scene.sampling``).

Every object samples one global cubic lattice of spacing ``s`` anchored at the
container's lower corner ``origin`` (sites ``origin + (i + 1/2) s``). The checks below
compare the sampled sets with exact lattice counts where the geometry allows one, and
with the continuum volume / s^3 where it does not; each test names its tolerance and
where that comes from.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from sphpipe.scene.load import LoadedScene, SceneError
from sphpipe.scene.sampling import lattice_in_box, load_mesh, sample_object, wall_particles
from sphpipe.scene.schema import BoxObject, CylinderObject, MeshObject, Scene, SphereObject
from sphpipe.sim.fluid.boundary import wall_layers
from sphpipe.sim.model import build, lattice_volume

REPO = Path(__file__).resolve().parents[1]


def _bunny_path():
    for p in (REPO / "assets" / "bunny.obj", REPO.parent / "shared" / "assets" / "bunny.obj"):
        if p.is_file():
            return p
    pytest.skip("bunny mesh not found at assets/bunny.obj nor ../shared/assets/bunny.obj")


def _resolve(p):
    return Path(p)


def _box(lo, hi):
    return BoxObject(name="b", material="m", shape="box", min=tuple(map(float, lo)),
                     max=tuple(map(float, hi)))


def _mesh(path, **kw):
    return MeshObject(name="mesh", material="m", shape="mesh", file=str(path), **kw)


def _sample(obj, origin, s):
    I, X, _ = sample_object(obj, np.asarray(origin, float), s, _resolve)
    return I, X


def _keys(I):
    return set(map(tuple, np.asarray(I).tolist()))


def _assert_on_lattice(I, X, origin, s):
    # positions are origin + (i + 1/2) s up to float rounding of the sum (1e-9 s is far
    # above the rounding, far below any lattice-offset mistake)
    np.testing.assert_allclose(X, np.asarray(origin) + (I + 0.5) * s, rtol=0, atol=1e-9 * s)


def _signed_volume(v, f):
    # divergence theorem: sum over triangles of a . (b x c) / 6 (> 0 for outward faces)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)


def _box_mesh(lo, hi, quads=False):
    """Vertices and outward-oriented triangles (or quads) of the box [lo, hi]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[(lo, hi)[(n >> k) & 1][k] for k in range(3)] for n in range(8)])
    faces = []
    for k in range(3):
        a, b = (k + 1) % 3, (k + 2) % 3
        for side in (0, 1):
            # corners of the face x_k = side, in cyclic order around it
            cyc = [(0, 0), (1, 0), (1, 1), (0, 1)]
            q = [(side << k) | (u << a) | (w << b) for u, w in cyc]
            # the cyclic order (a, b) has normal +e_k; reverse it on the low side
            faces.append(q if side == 1 else q[::-1])
    faces = np.array(faces, dtype=np.int64)
    if quads:
        return v, faces
    tris = np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]])
    return v, tris


def _write_mesh(path, v, cells, **kw):
    import meshio

    kind = "quad" if cells.shape[1] == 4 else "triangle"
    meshio.write(str(path), meshio.Mesh(v, [(kind, cells)]), **kw)
    return path


# --- boxes -------------------------------------------------------------------------

@pytest.mark.parametrize("s,origin,start,n", [
    (0.1, (0.0, 0.0, 0.0), (0, 0, 0), (7, 5, 6)),
    (0.1, (-1.0, 0.5, 2.0), (2, 3, 4), (7, 5, 6)),
    # spacings whose multiples are not exact in binary (0.03 * 3 != 0.09)
    (0.03, (0.37, -1.21, 0.0), (5, 0, 11), (13, 9, 10)),
    (0.0054, (0.0, 0.0, 0.0), (0, 0, 0), (27, 27, 54)),   # the dam-break column
])
def test_box_whole_number_of_spacings_fills_every_site(s, origin, start, n):
    # Exact: a box spanning n_k whole cells from a lattice plane holds exactly the
    # n_x n_y n_z sites origin + (i + 1/2) s, i = start .. start + n - 1 (no tolerance
    # on the count; positions to 1e-9 s).
    o, st, n = np.array(origin), np.array(start), np.array(n)
    lo, hi = o + st * s, o + (st + n) * s
    I, X = _sample(_box(lo, hi), o, s)
    assert len(X) == n.prod()
    expected = {(st[0] + i, st[1] + j, st[2] + k)
                for i in range(n[0]) for j in range(n[1]) for k in range(n[2])}
    assert _keys(I) == expected
    _assert_on_lattice(I, X, o, s)


@pytest.mark.parametrize("frac_lo,frac_hi", [
    ((2.3, 3.7, 4.0), (9.1, 8.2, 10.5)),
    ((0.49, 0.51, 0.999), (5.5, 6.01, 7.999)),
])
def test_box_not_whole_number_of_spacings_is_underfilled(frac_lo, frac_hi):
    # Exact: the box keeps the sites whose whole cell [x - s/2, x + s/2] lies inside it
    # (1e-9 s tolerance for rounding), and all of them: along each axis the count is
    # the number of whole cells, floor(hi/s) - ceil(lo/s) in lattice units.
    s = 0.05
    o = np.array([-0.2, 0.1, 0.35])
    lo, hi = o + np.array(frac_lo) * s, o + np.array(frac_hi) * s
    I, X = _sample(_box(lo, hi), o, s)
    _assert_on_lattice(I, X, o, s)
    tol = 1e-9 * s
    assert np.all(X - 0.5 * s >= lo - tol) and np.all(X + 0.5 * s <= hi + tol)
    per_axis = [math.floor(b + 1e-9) - math.ceil(a - 1e-9) for a, b in zip(frac_lo, frac_hi)]
    assert len(X) == math.prod(per_axis)
    assert len(X) * s**3 < np.prod(hi - lo)  # under- never over-filled


# --- spheres and cylinders -------------------------------------------------------------

def _all_sites_near(center, radius, o, s):
    """Every lattice site of a box 2 spacings larger than the shape's bounds."""
    c = np.asarray(center, float)
    return lattice_in_box(c - radius - 2 * s, c + radius + 2 * s, o, s)


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.5, 0.5, 0.5), (0.13, 0.37, 0.71)])
def test_sphere_count_and_radius(offset):
    # Continuum: a ball of radius R = 10 s holds (4/3) pi R^3 / s^3 = 4189 sites up to
    # the lattice-point discrepancy (measured 0.5-0.9 % here); 3 % is the brief's bound.
    # Exact: the sampled set is every lattice site with |x - c| <= R.
    s = 1.0 / 32
    o = np.array([0.25, -0.5, 1.0])
    R = 10 * s
    c = o + (20 + np.array(offset)) * s
    I, X = _sample(SphereObject(name="b", material="m", shape="sphere", center=tuple(c),
                                radius=R), o, s)
    _assert_on_lattice(I, X, o, s)
    assert abs(len(X) / (4 / 3 * math.pi * 10**3) - 1) < 0.03
    d = np.linalg.norm(X - c, axis=1)
    assert d.max() <= R * (1 + 1e-9)
    J, Y = _all_sites_near(c, R, o, s)
    assert _keys(I) == _keys(J[np.linalg.norm(Y - c, axis=1) <= R * (1 + 1e-9)])


@pytest.mark.parametrize("radius,offset", [
    (10, (0.0, 0.0, 0.0)),   # centre on a cell corner
    (10, (0.5, 0.5, 0.0)),   # centre on a site column in x, y
    (10, (0.3, 0.7, 0.0)),   # neither
    (12, (0.0, 0.0, 0.0)),
])
def test_cylinder_count_and_axis_symmetry(radius, offset):
    # Continuum: pi R^2 H / s^3 within 3 % (the brief's bound; measured <= 1 % for these
    # cases). The disk's lattice-point discrepancy is what limits R: at R = 8 s a
    # corner-centred disk holds 208 sites for 201.1 (+3.5 %), so R >= 10 s. H = 20 s
    # with the centre on a lattice plane along every axis, so that the end caps fall
    # between site layers: exactly 20 layers (a cap through a layer of sites adds a
    # whole layer, 5 %, which no count tolerance could absorb).
    # Exact: a cube-symmetric placement (same offset on all three axes up to a
    # permutation) gives the same count for axis x, y, z, and the x/y sets are the z set
    # with coordinates permuted.
    s = 1.0 / 32
    o = np.zeros(3)
    R, H = radius * s, 20 * s
    counts, sets = {}, {}
    for ax in "xyz":
        k = "xyz".index(ax)
        # put the axial coordinate's offset on the axis (0: cap between layers) and the
        # two radial offsets on the others, in cyclic order
        off = np.zeros(3)
        off[(k + 1) % 3], off[(k + 2) % 3] = offset[0], offset[1]
        c = o + (16 + off) * s
        I, X = _sample(CylinderObject(name="c", material="m", shape="cylinder", center=tuple(c),
                                      radius=R, height=H, axis=ax), o, s)
        _assert_on_lattice(I, X, o, s)
        d = X - c
        assert np.all(np.abs(d[:, k]) <= 0.5 * H * (1 + 1e-9))
        assert np.all(np.sum(np.delete(d, k, axis=1) ** 2, axis=1) <= R * R * (1 + 1e-9))
        assert len(np.unique(np.round(d[:, k] / s, 6))) == 20  # whole layers
        counts[ax] = len(X)
        # express indices in the cylinder's own frame (axial, radial1, radial2)
        sets[ax] = _keys(np.roll(I - 16, -k, axis=1)[:, [0, 1, 2]])
    assert counts["x"] == counts["y"] == counts["z"]
    assert sets["x"] == sets["y"] == sets["z"]
    assert abs(counts["z"] / (math.pi * radius**2 * 20) - 1) < 0.03


# --- meshes ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def meshio():
    return pytest.importorskip("meshio")


def test_box_mesh_fixture_is_closed_and_outward(meshio):
    # The test's own cube: every edge shared by exactly two faces with opposite
    # directions (closed, consistently oriented) and signed volume = +volume.
    v, f = _box_mesh((0, 0, 0), (2, 3, 4))
    edges = [(t[i], t[(i + 1) % 3]) for t in f.tolist() for i in range(3)]
    assert len(set(edges)) == len(edges)
    assert all((b, a) in set(edges) for a, b in edges)
    assert _signed_volume(v, f) == pytest.approx(24.0, rel=1e-12)


@pytest.mark.parametrize("fmt,quads,kw", [
    ("obj", False, {}), ("ply", False, {}), ("ply", False, {"binary": False}),
    ("stl", False, {"binary": True}),
    # meshio's STL reader probes an ASCII file as binary first and overflows harmlessly
    pytest.param("stl", False, {"binary": False},
                 marks=pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")),
    ("obj", True, {}), ("ply", True, {}),
])
def test_cube_mesh_gives_the_box_object_set(tmp_path, meshio, fmt, quads, kw):
    # Exact: a box mesh whose faces lie on lattice cell planes contains the same sites
    # (centre-inside test) as the box object (whole-cell test) of the same extent, in
    # every file format, and for quads (fanned into triangles by load_mesh). Sites on the
    # lattice column of a face diagonal (i == j) are the ray-parity edge case.
    s = 0.05
    o = np.array([-0.2, 0.1, 0.0])
    lo, hi = o + np.array([2, 3, 4]) * s, o + np.array([9, 8, 14]) * s
    path = _write_mesh(tmp_path / f"box.{fmt}", *_box_mesh(lo, hi, quads=quads), **kw)
    v, f = load_mesh(path)
    assert f.shape == (12, 3)
    # binary STL stores float32 vertices: 1e-6 relative, far below the s/2 margin
    assert _signed_volume(v, f) == pytest.approx(np.prod(hi - lo), rel=1e-6)
    I, X = _sample(_mesh(path), o, s)
    J, _ = _sample(_box(lo, hi), o, s)
    assert len(J) == 7 * 5 * 10
    assert _keys(I) == _keys(J)
    _assert_on_lattice(I, X, o, s)


def test_cube_mesh_with_vertices_on_lattice_columns(tmp_path, meshio):
    # Exact: the face planes and vertices of a cube at half-integer lattice coordinates
    # in x, y (vertex columns pass through sites) still give the whole-cell count in z:
    # sites at x = lo + (i + 1/2) s strictly inside in x, y, and the z faces between
    # layers. The cube spans [1.5, 8.5] s in x and y: sites 2..7 (6 of them) lie inside,
    # sites 1 and 8 lie on the faces (ambiguous) and are not counted here.
    s = 0.1
    o = np.zeros(3)
    lo, hi = np.array([1.5, 1.5, 2.0]) * s, np.array([8.5, 8.5, 9.0]) * s
    path = _write_mesh(tmp_path / "cube.obj", *_box_mesh(lo, hi))
    I, _ = _sample(_mesh(path), o, s)
    strict = {k for k in _keys(I) if 2 <= k[0] <= 7 and 2 <= k[1] <= 7}
    assert strict == {(i, j, k) for i in range(2, 8) for j in range(2, 8) for k in range(2, 9)}
    # no site outside the closed cube
    assert all(1 <= i <= 8 and 1 <= j <= 8 and 2 <= k <= 8 for i, j, k in _keys(I))


@pytest.fixture(scope="module")
def bunny():
    """The bunny, its spacing for ~30 spacings across, and its sampled lattice set."""
    pytest.importorskip("meshio")
    path = _bunny_path()
    v, f = load_mesh(path)
    s = float((v.max(0) - v.min(0)).max() / 30)
    I, X = _sample(_mesh(path), np.zeros(3), s)
    return path, v, f, s, I, X


def test_bunny_count_matches_signed_volume(bunny):
    # Continuum: N s^3 = |signed volume| (scale 1) within 3 % (the brief's bound;
    # measured +1 % at 30 spacings across). The volume is recomputed from the triangles;
    # the shipped mesh is closed with +0.0930 (outward faces).
    path, v, f, s, I, X = bunny
    vol = _signed_volume(v, f)
    assert vol == pytest.approx(0.0930, abs=5e-4)
    assert abs(len(X) * s**3 / abs(vol) - 1) < 0.03
    # all sites within the mesh's bounding box
    assert np.all(X >= v.min(0)) and np.all(X <= v.max(0))


def test_bunny_scale_is_applied(bunny):
    # Exact (up to rounding at the surface): scale 2 at spacing 2 s samples the
    # positions 2 x at the same lattice indices (a power-of-two scale is exact in
    # binary, so the set is identical); N is then |V| (2)^3 / (2 s)^3 = the same count.
    # Continuum: scale 1.5 at spacing s gives N s^3 = 1.5^3 |V| within 3 %.
    path, v, f, s, I, X = bunny
    I2, X2 = _sample(_mesh(path, scale=2.0), np.zeros(3), 2 * s)
    assert _keys(I2) == _keys(I)
    I3, X3 = _sample(_mesh(path, scale=1.5), np.zeros(3), s)
    assert abs(len(X3) * s**3 / (1.5**3 * abs(_signed_volume(v, f))) - 1) < 0.03


def test_bunny_translate_by_whole_spacings_shifts_the_set(bunny):
    # Exact: translating by t = (3, -2, 5) s moves the lattice set by (3, -2, 5)
    # indices (the surface moves with the lattice; only a site within float rounding,
    # ~1e-16, of the surface could flip, none does here).
    path, v, f, s, I, X = bunny
    shift = np.array([3, -2, 5])
    I2, X2 = _sample(_mesh(path, translate=tuple(shift * s)), np.zeros(3), s)
    assert _keys(I2) == _keys(I + shift)
    # and a translation by half a spacing changes the set but not the count by > 3 %
    I3, _ = _sample(_mesh(path, translate=(0.5 * s, 0.0, 0.0)), np.zeros(3), s)
    assert _keys(I3) != _keys(I)
    assert abs(len(I3) / len(I) - 1) < 0.03


def test_bunny_rotate_90_about_z_rotates_the_set(bunny):
    # Exact: Rz(90) maps (x, y, z) -> (-y, x, z), which maps the lattice anchored at 0
    # onto itself: site (i, j, k) -> (-j - 1, i, k). cos(90 deg) = 6e-17 instead of 0
    # moves vertices by ~1e-17, far from any site.
    path, v, f, s, I, X = bunny
    I2, _ = _sample(_mesh(path, rotate=(0.0, 0.0, 90.0)), np.zeros(3), s)
    rotated = np.stack([-I[:, 1] - 1, I[:, 0], I[:, 2]], axis=1)
    assert _keys(I2) == _keys(rotated)


def test_box_mesh_rotation_order_is_x_then_y_then_z(tmp_path, meshio):
    # Exact: the schema documents "rotation about x, then y, then z". For the box
    # [0,a] x [0,b] x [0,c]: Rx(90) gives [0,a] x [-c,0] x [0,b], then Ry(90) gives
    # [0,b] x [-c,0] x [-a,0] (the other order would give [0,c] x [0,a] x [0,b]).
    # Rz(90) alone gives [-b,0] x [0,a] x [0,c]. Each must equal the box object's set.
    s = 0.1
    a, b, c = 3 * s, 5 * s, 7 * s
    path = _write_mesh(tmp_path / "box.ply", *_box_mesh((0, 0, 0), (a, b, c)))
    o = np.array([-1.0, -1.0, -1.0])
    cases = [
        ((0.0, 0.0, 90.0), (-b, 0, 0), (0, a, c)),
        ((90.0, 0.0, 0.0), (0, -c, 0), (a, 0, b)),
        ((90.0, 90.0, 0.0), (0, -c, -a), (b, 0, 0)),
        ((0.0, 0.0, 180.0), (-a, -b, 0), (0, 0, c)),
    ]
    for rot, blo, bhi in cases:
        I, _ = _sample(_mesh(path, rotate=rot), o, s)
        J, _ = _sample(_box(blo, bhi), o, s)
        assert len(J) == 3 * 5 * 7
        assert _keys(I) == _keys(J), rot
    # scale first, then rotate, then translate: scale 2, Rz(90), translate (1, 0, 0) s
    I, _ = _sample(_mesh(path, scale=2.0, rotate=(0, 0, 90), translate=(s, 0, 0)), o, s)
    J, _ = _sample(_box((-2 * b + s, 0, 0), (s, 2 * a, 2 * c)), o, s)
    assert _keys(I) == _keys(J)


def test_load_mesh_errors(tmp_path, meshio):
    # A missing file and a file with no faces are scene errors (one line, names the file).
    with pytest.raises(SceneError, match="not found"):
        load_mesh(tmp_path / "missing.obj")
    p = tmp_path / "points.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(SceneError, match="points.obj"):
        load_mesh(p)


# --- wall particles ------------------------------------------------------------------

def _excess(X, lo, hi):
    """Per-axis distance of points outside the box [lo, hi] (0 on axes where inside)."""
    return np.maximum(np.maximum(lo - X, X - hi), 0.0)


def _nearest(q, W, chunk=256):
    """Distance from each probe q to its nearest point of W (brute force, chunked)."""
    out = np.empty(len(q))
    for a in range(0, len(q), chunk):
        d2 = np.sum((q[a:a + chunk, None, :] - W[None, :, :]) ** 2, axis=2)
        out[a:a + chunk] = np.sqrt(d2.min(axis=1))
    return out


def _lattice_keys(X, lo, s):
    """Lattice indices of positions lo + (i + 1/2) s, asserting they are on the lattice."""
    f = (X - lo) / s - 0.5
    i = np.round(f).astype(np.int64)
    np.testing.assert_allclose(f, i, atol=1e-6)
    return _keys(i)


@pytest.mark.parametrize("layers", [2, 3])
@pytest.mark.parametrize("open_top", [False, True])
def test_wall_whole_box_is_outer_minus_inner_lattice(layers, open_top):
    # Exact: for a box of whole spacings (8 x 6 x 10) the walls are the lattice sites of
    # the box grown by layers*s on every side (not above, with an open top) minus the
    # inner sites: count (nx+2L)(ny+2L)(nz+2L or nz+L) - nx ny nz, and as a set.
    s = 0.05
    lo = np.array([-0.2, 0.1, 0.0])
    n = np.array([8, 6, 10])
    hi = lo + n * s
    W = wall_particles(lo, hi, s, layers, open_top)
    top = 0 if open_top else layers
    outer = (n[0] + 2 * layers) * (n[1] + 2 * layers) * (n[2] + layers + top)
    assert len(W) == outer - n.prod()
    got = _lattice_keys(W, lo, s)
    assert len(got) == len(W)  # no duplicates
    full = {(i, j, k) for i in range(-layers, n[0] + layers) for j in range(-layers, n[1] + layers)
            for k in range(-layers, n[2] + top)}
    inner = {(i, j, k) for i in range(n[0]) for j in range(n[1]) for k in range(n[2])}
    assert got == full - inner


BOXES = [
    (np.array([0.0, 0.0, 0.0]), np.array([0.5832, 0.1458, 0.35]), 0.0054),  # dam break
    (np.array([-0.2, 0.1, 0.0]), np.array([-0.2 + 7.3 * 0.05, 0.1 + 5.8 * 0.05, 9.6 * 0.05]), 0.05),
    (np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0]), 0.07),  # 14 walls of 0.0714
]


@pytest.mark.parametrize("lo,hi,s", BOXES)
@pytest.mark.parametrize("open_top", [False, True])
def test_wall_clearance_thickness_and_open_top(lo, hi, s, open_top):
    # Exact by construction of the layers (positions lo - (j + 1/2) s etc.), tolerance
    # 1e-9 s for rounding:
    # - no wall particle in the open box (lo, hi), and each sits at least s/2 outside
    #   it along some axis (so fluid sites, at least s/2 inside, are >= s away);
    # - the shell is layers*s thick: the per-axis distance to the box is < layers*s
    #   (it is (layers - 1/2) s at most). Per axis, because the Euclidean distance of
    #   corner particles is sqrt(3) (layers - 1/2) s, which exceeds layers*s;
    # - with an open top nothing lies above hi[2].
    h = 2.0 * s
    L = wall_layers(s, h)
    assert L == 3  # ceil(h/s) + 1: the innermost wall layer has a full kernel support
    W = wall_particles(lo, hi, s, L, open_top)
    tol = 1e-9 * s
    inside = np.all((W > lo) & (W < hi), axis=1)
    assert not inside.any()
    e = _excess(W, lo, hi)
    assert np.all(e.max(axis=1) >= 0.5 * s - tol)
    assert e.max() <= (L - 0.5) * s + tol and e.max() < L * s
    assert len(np.unique(np.round(W / s, 6), axis=0)) == len(W)  # no duplicates
    if open_top:
        assert np.all(W[:, 2] <= hi[2] + tol)
        assert not np.any(W[:, 2] > hi[2])
    else:
        assert np.any(W[:, 2] > hi[2])


@pytest.mark.parametrize("lo,hi,s", BOXES[1:])
@pytest.mark.parametrize("open_top", [False, True])
def test_wall_shell_has_no_holes(lo, hi, s, open_top):
    # Coverage: every point of the shell [lo - L s, hi + L s] minus the box (minus the
    # region above hi[2] for an open top), faces, edges and corners alike, has a wall
    # particle within sqrt(3)/2 of the coarsest wall spacing (the half-diagonal of a
    # lattice cell: what a gap-free lattice guarantees). The in-plane wall spacing is
    # extent / round(extent / s), which may exceed s.
    L = 2
    W = wall_particles(lo, hi, s, L, open_top)
    ext = hi - lo
    sk = ext / np.maximum(np.round(ext / s), 1)
    reach = math.sqrt(3) / 2 * max(s, sk.max()) * (1 + 1e-9)
    rng = np.random.default_rng(7)
    glo, ghi = lo - L * s, hi + L * s
    if open_top:
        ghi[2] = hi[2]
    q = rng.uniform(glo, ghi, size=(20000, 3))
    q = q[~np.all((q > lo) & (q < hi), axis=1)][:3000]
    # bias half the probes to edges and corners: push two or three coordinates outside
    c = rng.uniform(glo, ghi, size=(1000, 3))
    for k in range(3):
        pick = rng.random(len(c)) < 0.7
        side = rng.random(len(c)) < 0.5
        if open_top and k == 2:
            side[:] = True
        c[pick & side, k] = rng.uniform(glo[k], lo[k], (pick & side).sum())
        c[pick & ~side, k] = rng.uniform(hi[k], ghi[k], (pick & ~side).sum())
    c = c[~np.all((c > lo) & (c < hi), axis=1)]
    q = np.concatenate([q, c])
    nearest = _nearest(q, W)
    assert nearest.max() <= reach


def test_wall_probe_sees_a_full_half_space():
    # Exact (whole-number box): a fluid probe p anywhere inside the box within h = L s of
    # the walls has as many wall particles within h as a complete lattice (spacing s,
    # anchored at lo) has sites outside the box within h: the wall is a full kernel
    # support deep next to faces, edges and corners.
    s = 0.1
    L = 2
    h = L * s
    lo = np.array([0.0, 0.0, 0.0])
    n = np.array([6, 7, 8])
    hi = lo + n * s
    W = wall_particles(lo, hi, s, L, False)
    g = [lo[k] + (np.arange(-L - 1, n[k] + L + 1) + 0.5) * s for k in range(3)]
    F = np.stack(np.meshgrid(*g, indexing="ij"), axis=-1).reshape(-1, 3)
    F_out = F[~np.all((F > lo) & (F < hi), axis=1)]
    rng = np.random.default_rng(3)
    p = rng.uniform(lo, hi, size=(4000, 3))
    p = p[np.min(np.minimum(p - lo, hi - p), axis=1) < h][:1500]
    p = np.concatenate([p, [lo + 0.3 * s, hi - 0.01 * s]])  # corners
    for q in p:
        got = np.count_nonzero(np.linalg.norm(W - q, axis=1) < h)
        want = np.count_nonzero(np.linalg.norm(F_out - q, axis=1) < h)
        assert got == want, q


# --- build: objects and walls on one lattice ------------------------------------------

def _scene(container_max, objects, s=0.1, open_top=True):
    return Scene.model_validate({
        "name": "t",
        "simulation": {"duration": 1.0, "particle_spacing": s},
        "container": {"min": [0.0, 0.0, 0.0], "max": list(container_max), "open_top": open_top},
        "materials": {"m": {"rest_density": 1000.0, "gas_constant": 100.0}},
        "objects": objects,
    })


def test_build_fill_and_walls_tile_one_lattice(tmp_path):
    # Exact: a box object filling a whole-number container (6 x 5 x 4 spacings) gives
    # all 120 sites, and fluid + wall particles are all sites of one lattice (anchored
    # at the container corner), none twice, none missing (count of the grown box).
    s = 0.1
    sc = _scene((0.6, 0.5, 0.4), [{"name": "fill", "shape": "box", "material": "m",
                                  "min": [0, 0, 0], "max": [0.6, 0.5, 0.4]}], s=s)
    model, st, bx = build(LoadedScene(scene=sc, text="", path=tmp_path / "t.toml"))
    assert st.n == 120
    # in_output_order gives (N, 3) whatever the State's internal layout
    A = np.concatenate([st.in_output_order("x"), bx])
    keys = _lattice_keys(A, model.lo, s)
    assert len(keys) == len(A)
    L = wall_layers(s, model.h)
    assert len(A) == (6 + 2 * L) * (5 + 2 * L) * (4 + L)


def test_build_overlap_first_object_keeps_the_sites(tmp_path):
    # Exact: where objects overlap the first listed keeps the lattice site: a sphere
    # listed after a box that covers half of it gets only the other half's sites, and
    # no site appears twice.
    s = 0.1
    objs = [{"name": "box", "shape": "box", "material": "m", "min": [0, 0, 0], "max": [1.0, 2.0, 2.0]},
            {"name": "ball", "shape": "sphere", "material": "m", "center": [1.0, 1.0, 1.0],
             "radius": 0.5}]
    sc = _scene((2.0, 2.0, 2.0), objs, s=s)
    model, st, bx = build(LoadedScene(scene=sc, text="", path=tmp_path / "t.toml"))
    x, oid = st.in_output_order("x"), st.in_output_order("object_id")
    keys = _lattice_keys(x, model.lo, s)
    assert len(keys) == st.n
    assert np.count_nonzero(oid == 0) == 10 * 20 * 20
    ball = x[oid == 1]
    assert np.all(ball[:, 0] > 1.0)
    Is, Xs = _sample(SphereObject(**objs[1]), model.lo, s)
    assert len(ball) == np.count_nonzero(Xs[:, 0] > 1.0)


# --- lattice volume ------------------------------------------------------------------

def test_lattice_volume_h2s_close_to_cell_volume():
    # Quadrature: the density kernel (Wendland C2) integrates to 1 over its support, so
    # its lattice sum is ~1/s^3; at h = 2 s the midpoint-rule error is a few percent
    # (measured 0.967 s^3; poly6 gave 0.990 s^3); 4 % is the bound.
    for s in (0.01, 0.0054, 1.0):
        assert abs(lattice_volume(s, 2 * s) / s**3 - 1) < 0.04


def test_lattice_volume_scales_as_s_cubed():
    # Exact up to rounding (1e-12): W(r, h) is h^-3 times a function of r/h, and the
    # lattice at fixed h/s is the same in units of s.
    ref = lattice_volume(1.0, 2.0)
    for s in (0.5, 0.0054, 3.0, 1e-3):
        assert lattice_volume(s, 2 * s) == pytest.approx(ref * s**3, rel=1e-12)
    assert lattice_volume(0.01, 0.03) == pytest.approx(lattice_volume(1.0, 3.0) * 1e-6, rel=1e-12)
