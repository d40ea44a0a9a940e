"""Checks of the uniform-grid neighbour search (``sphpipe.grid``) and of the
pair list built on it (``sphpipe.sim.neighbours.pair_list``), the one traversal the step's
passes read.

``neighbour_pairs(x, h, lo, hi)`` must return exactly the pairs (i, j), i < j, with
|x_i - x_j| < h (strict), rows sorted, whatever the grid does internally. The
reference is a brute-force O(N^2) numpy search that evaluates the squared distance
in the same floating-point order as the grid code (d0*d0 + d1*d1 + d2*d2 < h*h),
so the two agree bit for bit even for pairs at distance h up to round-off.
"""

import itertools

import numpy as np
import pytest

from sphpipe.sim.neighbours.pair_list import neighbour_pairs
from sphpipe.grid import Grid, counting_sort


def brute_pairs(x, h):
    """All (i, j), i < j, with |x_i - x_j|^2 < h^2, rows in lexicographic order."""
    x = np.asarray(x, dtype=np.float64)
    d0 = x[:, 0, None] - x[None, :, 0]
    d1 = x[:, 1, None] - x[None, :, 1]
    d2 = x[:, 2, None] - x[None, :, 2]
    r2 = d0 * d0 + d1 * d1 + d2 * d2
    i, j = np.nonzero(np.triu(r2 < h * h, k=1))  # row-major: already lexicographic
    return np.stack([i, j], axis=1).astype(np.int64)


def assert_exact(x, h, lo=None, hi=None):
    """neighbour_pairs equals the brute force, and its output is well formed."""
    got = neighbour_pairs(x, h, lo, hi)
    want = brute_pairs(x, h)
    assert got.dtype == np.int64
    assert got.ndim == 2 and got.shape[1] == 2
    if len(got):
        assert np.all(got[:, 0] < got[:, 1])
        # strictly increasing in lexicographic order: sorted and unique
        key = got[:, 0] * len(x) + got[:, 1]
        assert np.all(np.diff(key) > 0)
    if not np.array_equal(got, want):
        n = len(x)
        kg, kw = got[:, 0] * n + got[:, 1], want[:, 0] * n + want[:, 1]
        missing = [divmod(int(k), n) for k in np.setdiff1d(kw, kg)[:10]]
        extra = [divmod(int(k), n) for k in np.setdiff1d(kg, kw)[:10]]
        pytest.fail(f"{len(got)} pairs, brute force {len(want)}; "
                    f"missing (first 10) {missing}, extra (first 10) {extra}")
    return got


# --- random points -----------------------------------------------------------------------


@pytest.mark.parametrize("h", [0.013, 0.05, 0.1, 0.31])
def test_random_points_unit_box(h):
    x = np.random.default_rng(20240601).random((2000, 3))
    pairs = assert_exact(x, h)
    if h >= 0.05:
        assert len(pairs) > 100  # the test is not vacuous


@pytest.mark.parametrize("h", [0.04, 0.17])
def test_random_points_offset_anisotropic_box(h):
    # A box away from the origin with unequal sides, so dims differ per axis and the
    # x-fastest cell numbering and the row ranges are exercised in every direction.
    rng = np.random.default_rng(7)
    lo = np.array([-1.3, 2.0, 0.05])
    size = np.array([1.7, 0.5, 0.9])
    x = lo + size * rng.random((2000, 3))
    assert_exact(x, h)
    # and with the grid bounds given explicitly, slightly larger than the points' box
    assert_exact(x, h, lo=lo - 0.01, hi=lo + size + 0.02)


def test_clustered_points():
    # Many particles per cell in some cells and empty cells elsewhere.
    rng = np.random.default_rng(11)
    centres = rng.random((8, 3))
    x = np.concatenate([c + 0.02 * rng.standard_normal((200, 3)) for c in centres])
    assert_exact(x, 0.03)


def test_result_independent_of_input_order():
    rng = np.random.default_rng(3)
    x = rng.random((800, 3))
    h = 0.12
    base = neighbour_pairs(x, h)
    perm = rng.permutation(len(x))
    got = neighbour_pairs(x[perm], h)
    # map back to the original indices
    mapped = np.sort(perm[got], axis=1)
    mapped = mapped[np.lexsort((mapped[:, 1], mapped[:, 0]))]
    np.testing.assert_array_equal(mapped, base)


# --- points on cell borders ----------------------------------------------------------------


@pytest.mark.parametrize("h", [0.875, 0.1, 0.37])
def test_lattice_on_cell_borders(h):
    # Points at integer multiples of h from the grid origin lo = 0: every point lies
    # on a cell corner. With h = 7/8 (dyadic) the coordinates and the lattice spacing
    # are exact, so axis neighbours are at distance exactly h and must be excluded:
    # no pair at all. With h = 0.1 or 0.37, k*h is rounded and some lattice neighbours
    # end up an ulp closer than h; the grid must agree with the brute force on each.
    n = 7
    g = np.arange(n) * h
    x = np.array(list(itertools.product(g, g, g)))
    lo, hi = np.zeros(3), np.full(3, n * h)
    pairs = assert_exact(x, h, lo, hi)
    assert_exact(x, h)  # default bounds: lo = min(x) = 0 as well
    if h == 0.875:
        assert len(pairs) == 0


def test_pairs_at_exactly_h_and_just_below_across_borders():
    # h = 7/8 so that multiples of h and the offsets below are exact binary fractions.
    # Every cluster is a base point B on a cell corner (integer multiples of h from
    # lo = 0) and one partner B + u, clusters 3h apart so that no other pair exists.
    #   |u| == h exactly         -> excluded (the test is strict |d| < h)
    #   |u| == h (1 - 1e-12)     -> included
    # u runs along each axis, both signs (crossing one cell border), and along
    # (2, 3, 6)/8 with 2^2 + 3^2 + 6^2 = 7^2 (crossing borders in all three axes).
    h = 0.875
    units = []
    for k in range(3):
        for s in (1.0, -1.0):
            e = np.zeros(3)
            e[k] = s * h
            units.append(e)
    for signs in itertools.product((1.0, -1.0), repeat=3):
        units.append(np.array(signs) * np.array([2.0, 3.0, 6.0]) / 8.0)
    for perm in ((6.0, 2.0, 3.0), (3.0, 6.0, 2.0)):
        units.append(np.array(perm) / 8.0)

    points, expected = [], []
    slot = 0
    for u in units:
        assert np.dot(u, u) == h * h  # exact by construction
        for scale in (1.0, 1.0 - 1e-12):
            a, b, c = np.unravel_index(slot, (6, 6, 6))
            base = (3.0 * np.array([a, b, c]) + 1.0) * h
            slot += 1
            i = len(points)
            points.append(base)
            points.append(base + scale * u)
            if scale != 1.0:
                expected.append((i, i + 1))
    x = np.array(points)
    # sanity of the construction: exact-h partners are at exactly h in floating point
    d = x[1::2] - x[0::2]
    r2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
    assert np.all(r2[0::2] == h * h)
    assert np.all(r2[1::2] < h * h)

    lo, hi = np.zeros(3), np.full(3, 19.0 * h)
    got = assert_exact(x, h, lo, hi)
    np.testing.assert_array_equal(got, np.array(expected, dtype=np.int64))
    got = assert_exact(x, h)
    np.testing.assert_array_equal(got, np.array(expected, dtype=np.int64))


# --- a single cell ------------------------------------------------------------------


def test_all_points_in_one_cell_all_pairs():
    # h larger than the box diagonal: one cell, every pair is a neighbour.
    x = np.random.default_rng(5).random((300, 3))
    h = 2.0  # > sqrt(3)
    assert Grid(x.min(axis=0), x.max(axis=0) + 1e-12, h).ncell == 1
    pairs = assert_exact(x, h)
    n = len(x)
    assert len(pairs) == n * (n - 1) // 2


def test_all_points_in_one_cell_some_pairs():
    # h larger than the box side but smaller than its diagonal: still one cell, but
    # far corners are not neighbours, so the distance test inside a cell matters.
    x = np.random.default_rng(6).random((300, 3))
    h = 1.2
    assert Grid(x.min(axis=0), x.max(axis=0) + 1e-12, h).ncell == 1
    pairs = assert_exact(x, h)
    n = len(x)
    assert 0 < len(pairs) < n * (n - 1) // 2


def test_single_point_and_coincident_points():
    assert neighbour_pairs(np.array([[0.3, 0.2, 0.1]]), 0.1).shape == (0, 2)
    # coincident points (distance 0 < h) are neighbours
    x = np.array([[0.5, 0.5, 0.5]] * 4 + [[0.9, 0.5, 0.5]])
    got = assert_exact(x, 0.1)
    assert len(got) == 6


# --- points outside the grid bounds ---------------------------------------------------


@pytest.mark.parametrize("h", [0.05, 0.13])
def test_points_outside_explicit_bounds_are_clamped_exactly(h):
    # Points in [-1, 2]^3, grid only over [0.25, 0.75]^3: most points are clamped into
    # the border cells (including corner and edge cells, and cells on all six faces).
    rng = np.random.default_rng(99)
    x = -1.0 + 3.0 * rng.random((2000, 3))
    lo, hi = np.full(3, 0.25), np.full(3, 0.75)
    g = Grid(lo, hi, h)
    inside = np.all((x >= lo) & (x < hi), axis=1)
    assert inside.sum() < 0.1 * len(x)
    assert np.all(g.dims >= 2)
    assert_exact(x, h, lo, hi)


def test_points_outside_bounds_clustered_at_border():
    # Dense clusters just outside every face of the grid, and a grid smaller than h
    # in one direction (dims clamped to 1 there).
    rng = np.random.default_rng(1234)
    h = 0.1
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.0, 0.05])
    centres = np.array([
        [-0.05, 0.5, 0.02], [1.05, 0.5, 0.02], [0.5, -0.05, 0.02],
        [0.5, 1.05, 0.02], [0.5, 0.5, -0.3], [0.5, 0.5, 0.4], [1.2, 1.2, 0.5],
    ])
    x = np.concatenate([c + 0.06 * rng.standard_normal((150, 3)) for c in centres])
    assert Grid(lo, hi, h).dims.tolist() == [10, 10, 1]
    assert_exact(x, h, lo, hi)


# --- counting sort ----------------------------------------------------------------------


def _run_counting_sort(cells, ncell, counts_init=0):
    n = len(cells)
    cell_start = np.full(ncell + 1, -7, dtype=np.int64)
    order = np.full(n, -7, dtype=np.int64)
    counts = np.full(ncell, counts_init, dtype=np.int64)  # scratch, garbage on entry
    counting_sort(np.asarray(cells, dtype=np.int64), ncell, cell_start, order, counts)
    return cell_start, order


@pytest.mark.parametrize("n, ncell", [(1000, 37), (500, 2000), (1, 1), (64, 1)])
def test_counting_sort(n, ncell):
    rng = np.random.default_rng(n + ncell)
    # a few heavily repeated cells and many empty ones
    cells = rng.integers(0, ncell, n) if ncell > 1 else np.zeros(n, dtype=np.int64)
    cells[: n // 3] = cells[0]
    rng.shuffle(cells)
    cell_start, order = _run_counting_sort(cells, ncell, counts_init=123)

    # cell_start: prefix sum of the histogram
    assert cell_start[0] == 0 and cell_start[-1] == n
    np.testing.assert_array_equal(np.diff(cell_start), np.bincount(cells, minlength=ncell))
    # order: a permutation of 0..n-1
    np.testing.assert_array_equal(np.sort(order), np.arange(n))
    # sorted by cell, each cell's slots in [cell_start[c], cell_start[c+1])
    sc = cells[order]
    assert np.all(np.diff(sc) >= 0)
    for c in np.unique(cells):
        assert np.all(sc[cell_start[c]:cell_start[c + 1]] == c)
    # stable: equal cells keep their input order, i.e. exactly numpy's stable argsort
    np.testing.assert_array_equal(order, np.argsort(cells, kind="stable"))
    # deterministic and independent of the scratch content
    cell_start2, order2 = _run_counting_sort(cells, ncell, counts_init=-5)
    np.testing.assert_array_equal(cell_start2, cell_start)
    np.testing.assert_array_equal(order2, order)


def test_counting_sort_stability_small():
    cells = np.array([2, 0, 2, 1, 0, 2, 1])
    cell_start, order = _run_counting_sort(cells, 4)
    np.testing.assert_array_equal(cell_start, [0, 2, 4, 7, 7])
    np.testing.assert_array_equal(order, [1, 4, 3, 6, 0, 2, 5])


# --- rounding at cell borders ----------------------------------------------------------


def test_pair_an_ulp_below_h_across_two_borders():
    # 0.7999999999999999 * 10 -> cell 7, 0.8999999999999999 * 10 rounds to 9.0 -> cell 9,
    # yet their distance is 0.1 - 2e-17 and (d0*d0 < h*h) holds.
    h = 0.1
    x = np.array([[0.0, 0.0, 0.0], [0.7999999999999999, 0.0, 0.0], [0.8999999999999999, 0.0, 0.0]])
    assert brute_pairs(x, h).tolist() == [[1, 2]]
    assert_exact(x, h)
