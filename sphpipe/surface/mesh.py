"""Meshing one frame: phi on sparse blocks of nodes near the particles, marching cubes.

The node lattice starts one influence radius plus two nodes below the particles, so
its border is outside and every mesh closes; blocks.py evaluates it only in blocks that
particles reach and meshes only the blocks the surface crosses. ``implicit_field`` is the
same field on one dense grid, kept as the reference the tests compare the blocks with.
"""

import dataclasses
import math

import numba
import numpy as np

from ..sim.neighbours import Grid, SortedGrid
from .blocks import BLOCK, active_blocks, block_mesh, evaluate_blocks
from .implicit import NODE_GAP, evaluate_nodes
from .post import decimate, smooth


@dataclasses.dataclass(frozen=True)
class SurfaceParams:
    """Parameters of the implicit surface, all in metres except the thresholds.

    influence_radius : i_r of Eq. 24; default 2 particle spacings.
    radius : R of Eq. 23; default 0.6 spacings, which puts the surface of a flat
        lattice half a spacing above its top layer (the lattice cells' face) once
        f ~ 0.94 of a flat surface (EV_max ~ 1, tangential motion) is applied.
    grid_spacing : marching-cubes node spacing; default half a particle spacing.
    t_low, t_high : thresholds of Eq. 25 (paper: 0.4 and 2.0).
    correction : False gives plain Zhu & Bridson 2005 (f = 1).
    smooth_iterations : Taubin smoothing steps after marching cubes (post.py); 0 = off.
    decimate : fraction of the triangles removed by quadric decimation, in [0, 1); 0 = off.
    """

    influence_radius: float
    radius: float
    grid_spacing: float
    t_low: float = 0.4
    t_high: float = 2.0
    correction: bool = True
    smooth_iterations: int = 0
    decimate: float = 0.0

    def __post_init__(self):
        for name in ("influence_radius", "radius", "grid_spacing"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.t_low < self.t_high:
            raise ValueError(f"need 0 <= t_low < t_high, got {self.t_low}, {self.t_high}")
        if self.smooth_iterations < 0:
            raise ValueError(f"smooth_iterations must be >= 0, got {self.smooth_iterations}")
        if not 0.0 <= self.decimate < 1.0:
            raise ValueError(f"decimate must be in [0, 1), got {self.decimate}")

    @classmethod
    def from_spacing(cls, spacing, **overrides):
        d = dict(influence_radius=2.0 * spacing, radius=0.6 * spacing,
                 grid_spacing=0.5 * spacing)
        d.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**d)

    def as_dict(self):
        return dataclasses.asdict(self)


@dataclasses.dataclass
class SurfaceMesh:
    """A triangle mesh: vertices (V, 3) m, faces (F, 3) int, point_data name -> (V,)."""

    vertices: np.ndarray
    faces: np.ndarray
    point_data: dict


def _particle_grid(positions, lo, hi, ir):
    g = Grid(lo, hi, ir)
    sg = SortedGrid(g, len(positions))
    pt = np.ascontiguousarray(positions.T, dtype=np.float64)
    sg.sort(pt)
    return g, sg, np.ascontiguousarray(pt[:, sg.order])


def implicit_field(positions, params):
    """phi on a dense node grid around ``positions`` (N, 3): returns (phi, origin, dx)."""
    ir, dx = params.influence_radius, params.grid_spacing
    pad = ir + 2 * dx
    lo = positions.min(axis=0) - pad
    hi = positions.max(axis=0) + pad
    shape = np.ceil((hi - lo) / dx).astype(np.int64) + 1
    g, sg, ps = _particle_grid(positions, lo, hi, ir)
    phi = np.empty(tuple(shape), dtype=np.float64)
    evaluate_nodes(lo, dx, shape, ps[0], ps[1], ps[2], sg.cell_start, g.origin, g.cell,
                   g.dims, ir, params.radius, params.t_low, params.t_high, params.correction,
                   ir, NODE_GAP * dx, phi)
    return phi, lo, dx


def origin_of(positions, params):
    """The node lattice's origin (3,) m: one i_r plus two nodes below the particles."""
    return positions.min(axis=0) - (params.influence_radius + 2 * params.grid_spacing)


def surface_nodes(positions, params, block=BLOCK):
    """Marching-cubes mesh of phi = 0 in node units of the lattice at ``origin_of``.

    Returns vertices (V, 3) float and faces (F, 3) int64, outward winding.
    """
    ir, dx = params.influence_radius, params.grid_spacing
    lo = origin_of(positions, params)
    hi = positions.max(axis=0) + ir + 2 * dx
    nb = np.maximum(np.ceil((hi - lo) / (dx * block)).astype(np.int64), 1)
    g, sg, ps = _particle_grid(positions, lo, lo + dx * block * nb, ir)
    blocks = active_blocks(ps, lo, dx, ir, nb, block)
    phi = np.empty((len(blocks), block + 1, block + 1, block + 1))
    evaluate_blocks(blocks, lo, dx, block, ps[0], ps[1], ps[2], sg.cell_start, g.origin,
                    g.cell, g.dims, ir, params.radius, params.t_low, params.t_high,
                    params.correction, ir, NODE_GAP * dx, numba.get_num_threads(), phi)
    # phi < 0 inside; with "descent" the triangles wind counter-clockwise seen from
    # outside (outward normals, positive signed volume; tested)
    return block_mesh(phi, blocks, 0.0, block)


def reconstruct(positions, params, attributes=None):
    """The surface mesh of one frame.

    Parameters
    ----------
    positions : (N, 3) float, particle positions (m).
    params : SurfaceParams.
    attributes : dict name -> (N,) array, carried onto the vertices: float arrays as
        kernel-weighted means, integer arrays from the nearest particle.

    Returns
    -------
    SurfaceMesh (empty arrays when there are no particles).
    """
    positions = np.asarray(positions, dtype=np.float64)
    attributes = attributes or {}
    if len(positions) == 0:
        return SurfaceMesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64),
                           {k: np.zeros(0, dtype=np.asarray(v).dtype) for k, v in attributes.items()})
    verts, faces = surface_nodes(positions, params)
    verts = origin_of(positions, params) + params.grid_spacing * verts
    verts = smooth(verts, faces, params.smooth_iterations)
    verts, faces = decimate(verts, faces, params.decimate)
    if len(verts) == 0:
        return SurfaceMesh(verts, faces, {k: np.zeros(0, dtype=np.asarray(v).dtype)
                                          for k, v in attributes.items()})
    data = interpolate(verts, positions, attributes, params.influence_radius)
    return SurfaceMesh(verts, faces.astype(np.int64), data)


def interpolate(points, positions, attributes, ir):
    """Carry particle attributes onto ``points`` (weighted mean or nearest particle)."""
    from .implicit import _nearest_and_weights

    if not attributes:
        return {}
    lo = np.minimum(positions.min(axis=0), points.min(axis=0)) - ir
    hi = np.maximum(positions.max(axis=0), points.max(axis=0)) + ir
    g, sg, ps = _particle_grid(positions, lo, hi, ir)
    order = sg.order
    names = list(attributes)
    floats = [n for n in names if np.asarray(attributes[n]).dtype.kind == "f"]
    fvals = (np.stack([np.asarray(attributes[n], dtype=np.float64)[order] for n in floats])
             if floats else np.zeros((0, len(positions))))
    nearest, fout = _nearest_and_weights(np.ascontiguousarray(points), ps[0], ps[1], ps[2],
                                         sg.cell_start, g.origin, g.cell, g.dims, ir, fvals)
    out = {}
    for n in names:
        a = np.asarray(attributes[n])
        if a.dtype.kind == "f":
            out[n] = fout[floats.index(n)].astype(a.dtype)
        else:
            out[n] = a[order][nearest]
    return out
