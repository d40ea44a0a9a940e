"""Helpers shared by the surface tests: lattice samples, exact distances, mesh checks."""

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from sphpipe.surface.implicit import jacobian_at

S = 0.02  # particle spacing (m)


def f_of_ev(ev, t_low, t_high):
    """Eqs. 25-26, written out here rather than imported (the test's own reference)."""
    ev = np.asarray(ev, dtype=float)
    g = np.clip((t_high - ev) / (t_high - t_low), 0.0, 1.0)
    return g ** 3 - 3.0 * g ** 2 + 3.0 * g


def phi_reference(points, particles, params):
    """phi of Eq. 26 at ``points`` from jacobian_at and the formula (not from the node loop)."""
    rbar, _, ev = jacobian_at(points, particles, params.influence_radius)
    f = f_of_ev(ev, params.t_low, params.t_high) if params.correction else 1.0
    return np.linalg.norm(np.asarray(points) - rbar, axis=1) - params.radius * f


def box_sites(lo, hi):
    """Integer lattice indices (M, 3) of the sites lo <= i < hi."""
    axes = [np.arange(lo[a], hi[a]) for a in range(3)]
    return np.array(np.meshgrid(*axes, indexing="ij")).reshape(3, -1).T


def ball_sites(radius, centre):
    """Indices of every lattice site within ``radius`` (in spacings) of ``centre`` (in spacings)."""
    n = int(math.ceil(radius + np.abs(centre).max())) + 1
    idx = box_sites((-n, -n, -n), (n + 1, n + 1, n + 1))
    return idx[np.linalg.norm(idx - np.asarray(centre), axis=1) <= radius]


def signed_distance_to_cells(points, sites):
    """Signed distance (in spacings, > 0 outside) from ``points`` (in spacings) to the
    surface of the union of the unit cells centred on the integer ``sites``. Exact: the
    minimum distance to the boundary faces (unit squares between an occupied and an empty
    cell), the sign from the occupancy of the cell holding the point."""
    lo = sites.min(axis=0) - 1
    occ = np.zeros(tuple(sites.max(axis=0) - lo + 2), dtype=bool)
    occ[tuple((sites - lo).T)] = True
    flo, fhi = [], []
    for ax in range(3):
        for sign in (-1, 1):
            nb = np.roll(occ, -sign, axis=ax)  # the neighbour cell in direction sign along ax
            cells = np.argwhere(occ & ~nb) + lo
            a = cells - 0.5
            b = cells + 0.5
            a[:, ax] = b[:, ax] = cells[:, ax] + 0.5 * sign
            flo.append(a)
            fhi.append(b)
    flo, fhi = np.concatenate(flo), np.concatenate(fhi)
    dist = np.empty(len(points))
    for k in range(0, len(points), 1000):
        p = points[k:k + 1000, None, :]
        e = np.maximum(np.maximum(flo[None] - p, 0.0), p - fhi[None])
        dist[k:k + 1000] = np.sqrt((e * e).sum(-1)).min(axis=1)
    cell = np.floor(points + 0.5).astype(np.int64) - lo
    ok = np.all((cell >= 0) & (cell < np.array(occ.shape)), axis=1)
    inside = np.zeros(len(points), dtype=bool)
    inside[ok] = occ[tuple(cell[ok].T)]
    return np.where(inside, -dist, dist)


def components(mesh):
    """(number of connected components, label per vertex) of the mesh's vertex graph."""
    f = mesh.faces
    i = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    j = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    n = len(mesh.vertices)
    g = coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    return connected_components(g, directed=False)


def edge_report(faces):
    """Undirected edge counts and whether every directed edge occurs once (consistent winding)."""
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    undirected = np.sort(directed, axis=1)
    _, counts = np.unique(undirected, axis=0, return_counts=True)
    n_directed_unique = len(np.unique(directed, axis=0))
    return counts, n_directed_unique == len(directed)


def signed_volume(vertices, faces):
    v = vertices[faces]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


# ----------------------------------------------------------------------------- shapes

def l_shape():
    """12 x 12 x 6 block less a 6 x 6 quadrant: one concave vertical edge at x = y = 5.5."""
    b = box_sites((0, 0, 0), (12, 12, 6))
    sites = b[~((b[:, 0] >= 6) & (b[:, 1] >= 6))]
    return sites, lambda p: np.hypot(p[:, 0] - 5.5, p[:, 1] - 5.5) < 2.0


def notch():
    """14 x 8 x 8 block with a notch 4 wide and 4 deep across its top (two concave edges)."""
    b = box_sites((0, 0, 0), (14, 8, 8))
    sites = b[~((b[:, 0] >= 5) & (b[:, 0] < 9) & (b[:, 2] >= 4))]
    return sites, lambda p: (p[:, 0] > 3.5) & (p[:, 0] < 9.5) & (p[:, 2] > 2.5)


TWO_R = 5.0
TWO_C = np.array([0.3, 0.1, 0.2])


def two_spheres(gap):
    """Two lattice spheres (radius 5 S) side by side along x; ``gap`` is the distance in
    spacings between their facing outermost sites (gap 2 = one empty lattice row, cell
    faces 1 S apart, expected offset surfaces 1 - 2 delta ~ 0.95 S apart)."""
    a = ball_sites(TWO_R, TWO_C)
    shift = a[:, 0].max() - a[:, 0].min() + gap
    sites = np.r_[a, a + [shift, 0, 0]]
    x0 = a[:, 0].max()
    return sites, lambda p: (p[:, 0] > x0 - 1.0) & (p[:, 0] < x0 + gap + 1.0)


def ridge_height(mesh, s, lo_xy, size, wavelengths=(1.0, 4.0)):
    """RMS height (in spacings ``s``) of a mesh's upward-facing surface over the square
    ``lo_xy`` + [0, ``size``]^2, counting only wavelengths within ``wavelengths`` (in
    spacings): the particle-row ridges. The heights of the upward vertices (normal z >
    0.5) are interpolated linearly onto an s/2 grid over the square (scipy's griddata;
    binning vertices into cells of the marching-cubes spacing left cells empty where the
    vertices sit on the cell edges), lose their best-fit plane, then Parseval on the 2-D
    FFT gives the band's RMS."""
    from scipy.interpolate import griddata

    v, n = mesh.vertices, mesh.point_data["normals"]
    up = n[:, 2] > 0.5
    cell = 0.5 * s
    m = int(round(size / cell))
    axis = lo_xy[:, None] + (np.arange(m) + 0.5) * cell
    gx, gy = np.meshgrid(axis[0], axis[1], indexing="ij")
    height = griddata(v[up, :2], v[up, 2], (gx, gy), method="linear")
    assert np.isfinite(height).all(), "the window reaches beyond the upward surface"
    x, y = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    a = np.c_[x.ravel(), y.ravel(), np.ones(m * m)]
    height -= (a @ np.linalg.lstsq(a, height.ravel(), rcond=None)[0]).reshape(m, m)
    spectrum = np.fft.fft2(height)
    k = np.hypot(*np.meshgrid(np.fft.fftfreq(m, cell), np.fft.fftfreq(m, cell), indexing="ij"))
    wavelength = np.where(k > 0, 1.0 / np.maximum(k, 1e-300), np.inf) / s
    band = (wavelength >= wavelengths[0]) & (wavelength <= wavelengths[1])
    return float(np.sqrt((np.abs(spectrum[band]) ** 2).sum()) / (m * m) / s)


def shell_sphere(outer, seed=0):
    """A ball sampled without a staircase (in spacings): shells at radii outer, outer - 1,
    ... down to 0.3, each with 4 pi r^2 particles on a Fibonacci spiral turned by a seeded
    random angle (the lattice's number density)."""
    rng = np.random.default_rng(seed)
    shells, r = [], outer
    while r > 0.3:
        n = max(1, int(round(4.0 * math.pi * r * r)))
        i = np.arange(n) + 0.5
        theta = np.arccos(1.0 - 2.0 * i / n)
        lon = math.pi * (1.0 + 5.0 ** 0.5) * i + rng.uniform(0.0, 2.0 * math.pi)
        shells.append(r * np.c_[np.sin(theta) * np.cos(lon), np.sin(theta) * np.sin(lon),
                                np.cos(theta)])
        r -= 1.0
    return np.concatenate(shells)
