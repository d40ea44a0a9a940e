"""Filling shapes with particles on one global cubic lattice, and the wall particles.

All objects sample the same lattice, anchored at the container's lower corner
(points at ``min + (i + 1/2) s``), so touching objects sit exactly one spacing apart
and overlaps are detected exactly by lattice index: where objects overlap, the
object listed first keeps the lattice site.
"""

import math
import os

import numpy as np
from numba import njit

from .load import SceneError


def _axis_sites(lo, hi, origin, s):
    """Lattice coordinates origin + (i + 1/2) s that lie in [lo, hi] (with a tiny tolerance)."""
    eps = 1e-9 * s
    i0 = math.ceil((lo - origin) / s - 0.5 - 1e-9)
    i1 = math.floor((hi - origin) / s - 0.5 + 1e-9)
    idx = np.arange(i0, i1 + 1, dtype=np.int64)
    coords = origin + (idx + 0.5) * s
    keep = (coords >= lo - eps) & (coords <= hi + eps)
    return idx[keep], coords[keep]


def lattice_in_box(lo, hi, origin, s):
    """Integer lattice indices (M, 3) and positions (M, 3) of sites inside the box [lo, hi]."""
    idx = []
    crd = []
    for k in range(3):
        i, c = _axis_sites(lo[k], hi[k], origin[k], s)
        idx.append(i)
        crd.append(c)
    I = np.stack(np.meshgrid(*idx, indexing="ij"), axis=-1).reshape(-1, 3)
    X = np.stack(np.meshgrid(*crd, indexing="ij"), axis=-1).reshape(-1, 3)
    return I, X


def _rotation(deg):
    ax, ay, az = np.radians(deg)
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    return rz @ ry @ rx


def load_mesh(path, scale=1.0, rotate=(0.0, 0.0, 0.0), translate=(0.0, 0.0, 0.0)):
    """Vertices (V, 3) and triangles (F, 3) of a mesh file, transformed.

    Reads OBJ, PLY and STL through meshio; polygons are fanned into triangles.
    Raises SceneError if the file is missing, unreadable or has no triangles.
    """
    import warnings

    import meshio  # imported here: only mesh objects need it

    if not os.path.isfile(path):
        raise SceneError(f"mesh file {path} not found")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # meshio's ASCII STL reader warns harmlessly
            m = meshio.read(path)
    except Exception as e:  # meshio raises many kinds for malformed files
        raise SceneError(f"cannot read mesh {path} ({type(e).__name__}: {e})") from None
    tris = []
    for block in m.cells:
        c = np.asarray(block.data)
        if block.type == "triangle":
            tris.append(c)
        elif block.type == "quad" or block.type.startswith("polygon"):
            for k in range(1, c.shape[1] - 1):
                tris.append(c[:, [0, k, k + 1]])
        elif block.type not in ("vertex", "line"):
            raise SceneError(f"mesh {path} holds '{block.type}' cells; expected a closed "
                             "surface of triangles or polygons")
    if not tris:
        raise SceneError(f"mesh {path} has no triangles")
    faces = np.concatenate(tris).astype(np.int64)
    v = np.asarray(m.points[:, :3], dtype=np.float64) * scale
    v = v @ _rotation(rotate).T + np.asarray(translate, dtype=np.float64)
    return v, faces


@njit(cache=True)
def _inside_mesh(points, v, f):
    """Parity of +z ray crossings: True where a point is inside the closed mesh.

    The ray is nudged by a tiny irrational offset in x, y so that it misses mesh
    edges and vertices that lie exactly on lattice columns.
    """
    n = points.shape[0]
    inside = np.zeros(n, dtype=np.bool_)
    for p in range(n):
        px = points[p, 0] + 1.234567e-9
        py = points[p, 1] + 2.345678e-9
        pz = points[p, 2]
        count = 0
        for t in range(f.shape[0]):
            a = f[t, 0]
            b = f[t, 1]
            c = f[t, 2]
            ax, ay = v[a, 0], v[a, 1]
            bx, by = v[b, 0], v[b, 1]
            cx, cy = v[c, 0], v[c, 1]
            if px < min(ax, bx, cx) or px > max(ax, bx, cx):
                continue
            if py < min(ay, by, cy) or py > max(ay, by, cy):
                continue
            # barycentric coordinates of (px, py) in the projected triangle
            det = (by - cy) * (ax - cx) + (cx - bx) * (ay - cy)
            if det == 0.0:
                continue
            l1 = ((by - cy) * (px - cx) + (cx - bx) * (py - cy)) / det
            l2 = ((cy - ay) * (px - cx) + (ax - cx) * (py - cy)) / det
            l3 = 1.0 - l1 - l2
            if l1 < 0.0 or l2 < 0.0 or l3 < 0.0:
                continue
            z = l1 * v[a, 2] + l2 * v[b, 2] + l3 * v[c, 2]
            if z > pz:
                count += 1
        inside[p] = (count % 2) == 1
    return inside


def shape_bounds(obj, resolve):
    """Axis-aligned bounds (lo, hi) of a scene object, and mesh data if any."""
    if obj.shape == "box":
        return np.array(obj.min, float), np.array(obj.max, float), None
    if obj.shape == "sphere":
        c = np.array(obj.center, float)
        return c - obj.radius, c + obj.radius, None
    if obj.shape == "cylinder":
        c = np.array(obj.center, float)
        ext = np.full(3, obj.radius)
        ext["xyz".index(obj.axis)] = 0.5 * obj.height
        return c - ext, c + ext, None
    v, f = load_mesh(resolve(obj.file), obj.scale, obj.rotate, obj.translate)
    return v.min(axis=0), v.max(axis=0), (v, f)


def sample_object(obj, origin, s, resolve):
    """Lattice indices (M, 3) and positions (M, 3) of the sites inside one object.

    A box keeps the sites whose whole lattice cell (side s) lies inside it, so a box
    that is not a whole number of spacings is under- rather than over-filled and its
    particles stay at least s/2 from a container wall it touches. Other shapes keep
    the sites whose centre lies inside.
    """
    lo, hi, mesh = shape_bounds(obj, resolve)
    if obj.shape == "box":
        I, X = lattice_in_box(lo + 0.5 * s, hi - 0.5 * s, origin, s)
        return I, X, (lo, hi)
    I, X = lattice_in_box(lo, hi, origin, s)
    if len(X) == 0:
        keep = np.ones(0, dtype=bool)
    elif obj.shape == "sphere":
        keep = np.sum((X - np.array(obj.center)) ** 2, axis=1) <= obj.radius**2 * (1 + 1e-12)
    elif obj.shape == "cylinder":
        k = "xyz".index(obj.axis)
        d = X - np.array(obj.center)
        radial = np.sum(np.delete(d, k, axis=1) ** 2, axis=1)
        keep = (radial <= obj.radius**2 * (1 + 1e-12)) & (np.abs(d[:, k]) <= 0.5 * obj.height + 1e-9 * s)
    else:
        keep = _inside_mesh(np.ascontiguousarray(X), mesh[0], mesh[1])
    return I[keep], X[keep], (lo, hi)


def wall_particles(lo, hi, s, layers, open_top):
    """Boundary particles: ``layers`` lattice layers outside each wall of the box [lo, hi].

    Along each axis the inner coordinates are spread evenly over the box (spacing
    extent/round(extent/s), within half a percent of s for sensible boxes), so the wall
    lattice matches both walls of the axis exactly; edges and corners are filled too,
    so a fluid particle anywhere near a wall sees a full kernel support.
    """
    axes = []
    for k in range(3):
        n = max(int(round((hi[k] - lo[k]) / s)), 1)
        sk = (hi[k] - lo[k]) / n
        inner = lo[k] + (np.arange(n) + 0.5) * sk
        below = lo[k] - (np.arange(layers)[::-1] + 0.5) * s
        above = hi[k] + (np.arange(layers) + 0.5) * s
        if open_top and k == 2:
            above = above[:0]
        axes.append((below, inner, above))
    coords = [np.concatenate(a) for a in axes]
    X = np.stack(np.meshgrid(*coords, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = np.ones(len(X), dtype=bool)
    for k in range(3):
        inside &= (X[:, k] > lo[k]) & (X[:, k] < hi[k])
    return np.ascontiguousarray(X[~inside])
