"""Meshing one frame: phi on sparse blocks of nodes near the particles, marching cubes.

The node lattice starts one influence radius plus two nodes below the particles, so
its border is outside and every mesh closes; blocks.py evaluates it only in blocks that
particles reach and meshes only the blocks the surface crosses. ``implicit_field`` is the
same field on one dense grid, kept as the reference the tests compare the blocks with.
"""

import dataclasses

import numba
import numpy as np

from ..grid import Grid, SortedGrid
from .blocks import BLOCK, active_blocks, block_mesh, evaluate_blocks
from .implicit import NODE_GAP, evaluate_nodes
from ..phases import Phase
from .post import decimate, smooth


# R / s with i_r = 3 s that puts a flat lattice's surface d* = 0.50 s above its top
# layer, as R = 0.6 s does with i_r = 2 s (bisected on tests/test_surface.py's slab)
LIQUID_R = 0.82


@dataclasses.dataclass(frozen=True)
class SurfaceParams:
    """Parameters of the implicit surface, all in metres except the thresholds.

    influence_radius : i_r of Eq. 24 for solid particles (and for every particle when
        no phase is given); default 2 particle spacings.
    radius : R of Eq. 23 with it; default 0.6 spacings, which puts the surface of a flat
        lattice half a spacing above its top layer (the lattice cells' face) once
        f ~ 0.94 of a flat surface (EV_max ~ 1, tangential motion) is applied.
    liquid_influence_radius, liquid_radius : i_r and R for liquid particles; default 3
        and 0.82 spacings (again half a spacing above a flat top layer). A flowing
        liquid's particles are not on a lattice: with i_r = 2 spacings the surface
        follows their rows (ridges 1.5 to 4 spacings long, measured on the dam break);
        3 spacings averages over them. Solids keep the lattice they were sampled on
        and, with 2 spacings, their sharp concave edges (Solenthaler 2007 §Surface Reconstruction).
        The two surfaces are joined as the smooth union of their fields.
        None: liquids use ``influence_radius`` and ``radius``.
    grid_spacing : marching-cubes node spacing; default half a particle spacing.
    iso : the level of phi (m) the surface is drawn at, phi = iso; default 0, the
        paper's surface. Raising it moves the surface outward, lowering it inward, by
        more than iso (1.5 to 1.65 iso on a ball of particles, tests/test_surface_iso.py:
        near the surface rbar moves along with x). It must lie between -R and i_r - R of
        both fields (iso_range): beyond, no node is inside (phi >= -R) or the surface
        reaches the edge of the particles' influence, where phi is not defined.
    t_low, t_high : thresholds of Eq. 25 (paper: 0.4 and 2.0).
    correction : False gives plain Zhu & Bridson 2005 (f = 1).
    smooth_iterations : Taubin smoothing steps after marching cubes (post.py); 0 = off.
    decimate : fraction of the triangles removed by quadric decimation, in [0, 1); 0 = off.
    """

    influence_radius: float
    radius: float
    grid_spacing: float
    liquid_influence_radius: float | None = None
    liquid_radius: float | None = None
    iso: float = 0.0
    t_low: float = 0.4
    t_high: float = 2.0
    correction: bool = True
    smooth_iterations: int = 0
    decimate: float = 0.0

    def __post_init__(self):
        for name in ("influence_radius", "radius", "grid_spacing",
                     "liquid_influence_radius", "liquid_radius"):
            if getattr(self, name) is not None and not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.t_low < self.t_high:
            raise ValueError(f"need 0 <= t_low < t_high, got {self.t_low}, {self.t_high}")
        if self.smooth_iterations < 0:
            raise ValueError(f"smooth_iterations must be >= 0, got {self.smooth_iterations}")
        if not 0.0 <= self.decimate < 1.0:
            raise ValueError(f"decimate must be in [0, 1), got {self.decimate}")
        lo, hi = self.iso_range()
        if self.iso != 0.0 and not lo < self.iso < hi:  # 0: the paper's surface, always
            raise ValueError(f"iso must be between {lo:.4g} and {hi:.4g} m (-R and i_r - R), "
                             f"got {self.iso}")

    @classmethod
    def from_spacing(cls, spacing, **overrides):
        """The defaults for particle spacing ``spacing`` (m), with ``overrides`` (None:
        the default). An ``influence_radius`` or ``radius`` given without its liquid
        counterpart sets both: the user asked for one surface."""
        d = dict(influence_radius=2.0 * spacing, radius=0.6 * spacing,
                 grid_spacing=0.5 * spacing, liquid_influence_radius=3.0 * spacing,
                 liquid_radius=LIQUID_R * spacing)
        given = {k: v for k, v in overrides.items() if v is not None}
        if ("influence_radius" in given or "radius" in given) and not (
                "liquid_influence_radius" in given or "liquid_radius" in given):
            d["liquid_influence_radius"] = d["liquid_radius"] = None
        d.update(given)
        return cls(**d)

    def liquid(self):
        """(i_r, R) for liquid particles."""
        return (self.liquid_influence_radius or self.influence_radius,
                self.liquid_radius or self.radius)

    def iso_range(self):
        """(lowest, highest) iso, open at both ends: -R and i_r - R, the narrowest of the
        solid and the liquid field's."""
        fields = ((self.influence_radius, self.radius), self.liquid())
        return -min(r for _, r in fields), min(ir - r for ir, r in fields)

    def reach(self):
        """The largest influence radius in use (m)."""
        return max(self.influence_radius, self.liquid()[0])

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
    """phi - iso on a dense node grid around ``positions`` (N, 3), every particle with the
    solid i_r and R (surface_nodes without ``liquid``): returns (phi - iso, origin, dx)."""
    ir, dx, reach = params.influence_radius, params.grid_spacing, params.reach()
    pad = reach + 2 * dx
    lo = positions.min(axis=0) - pad
    hi = positions.max(axis=0) + pad
    shape = np.ceil((hi - lo) / dx).astype(np.int64) + 1
    g, sg, ps = _particle_grid(positions, lo, hi, ir)
    phi = np.empty(tuple(shape), dtype=np.float64)
    evaluate_nodes(lo, dx, shape, ps[0], ps[1], ps[2], sg.cell_start, g.origin, g.cell,
                   g.dims, ir, params.radius, params.iso, params.t_low, params.t_high,
                   params.correction, reach, NODE_GAP * dx, phi)
    return phi, lo, dx


def origin_of(positions, params):
    """The node lattice's origin (3,) m: the largest i_r plus two nodes below the particles."""
    return positions.min(axis=0) - (params.reach() + 2 * params.grid_spacing)


def surface_nodes(positions, params, liquid=None, block=BLOCK):
    """Marching-cubes mesh of phi = iso in node units of the lattice at ``origin_of``.

    ``liquid`` (N,) bool marks the particles whose field uses the liquid i_r and R
    (None: none of them); phi is the union of the liquid and the solid field
    (smooth_union with the solid R as blend width).
    Returns vertices (V, 3) float and faces (F, 3) int64, outward winding.
    """
    dx, reach = params.grid_spacing, params.reach()
    lo = origin_of(positions, params)
    hi = positions.max(axis=0) + reach + 2 * dx
    nb = np.maximum(np.ceil((hi - lo) / (dx * block)).astype(np.int64), 1)
    top = lo + dx * block * nb
    pt = np.ascontiguousarray(positions.T, dtype=np.float64)
    blocks = active_blocks(pt, lo, dx, reach, nb, block)
    phi = np.full((len(blocks), block + 1, block + 1, block + 1), np.inf)
    part = np.empty_like(phi)
    liquid = np.zeros(len(positions), bool) if liquid is None else np.asarray(liquid, bool)
    for keep, (ir, radius) in ((~liquid, (params.influence_radius, params.radius)),
                               (liquid, params.liquid())):
        if not keep.any():
            continue
        g, sg, ps = _particle_grid(positions[keep], lo, top, ir)
        evaluate_blocks(blocks, lo, dx, block, ps[0], ps[1], ps[2], sg.cell_start, g.origin,
                        g.cell, g.dims, ir, radius, params.iso, params.t_low, params.t_high,
                        params.correction, reach, NODE_GAP * dx, numba.get_num_threads(),
                        part)
        smooth_union(phi, part, params.radius, out=phi)  # of phi - iso: the union - iso
    # phi - iso < 0 inside; with "descent" the triangles wind counter-clockwise seen from
    # outside (outward normals, positive signed volume; tested). iso shifts the field, not
    # marching cubes' level: the field keeps its nodes off 0 (NODE_GAP), which blocks.py
    # needs to tell each vertex's edge
    return block_mesh(phi, blocks, 0.0, block)


def smooth_union(a, b, k, out=None):
    """min(a, b), rounded where a and b are within ``k`` of each other: the polynomial
    smooth minimum min(a, b) - k h^2 / 4, h = max(k - |a - b|, 0) / k (Quilez 2013).
    Where a liquid meets a solid the two offset surfaces would meet in a sharp groove;
    this fills it with a fillet at most k/4 deep. Elsewhere it is min(a, b) exactly."""
    with np.errstate(invalid="ignore"):  # inf - inf where neither field has a particle
        h = np.clip(k - np.abs(a - b), 0.0, None) / k
    h = np.nan_to_num(h, nan=0.0)
    return np.subtract(np.minimum(a, b), 0.25 * k * h * h, out=out)


def liquid_mask(attributes):
    """Which particles are liquid: from ``attributes['phase']`` (liquid, and liquid fixed
    outside an open tank), None when there is no phase."""
    phase = attributes.get("phase") if attributes else None
    if phase is None:
        return None
    return np.isin(np.asarray(phase), (Phase.LIQUID, Phase.BOUNDARY))


def reconstruct(positions, params, attributes=None):
    """The surface mesh of one frame.

    Parameters
    ----------
    positions : (N, 3) float, particle positions (m).
    params : SurfaceParams.
    attributes : dict name -> (N,) or (N, k) array, carried onto the vertices: float
        arrays as kernel-weighted means, integer arrays from the nearest particle. A
        ``phase`` array (phases.Phase codes) picks the liquid particles, whose field
        uses the liquid i_r and R; without it every particle uses the solid ones.

    Returns
    -------
    SurfaceMesh with ``normals`` (V, 3) in point_data too (empty arrays when there are
    no particles).
    """
    positions = np.asarray(positions, dtype=np.float64)
    attributes = attributes or {}

    def empty():
        data = {k: np.zeros((0,) + np.shape(v)[1:], dtype=np.asarray(v).dtype)
                for k, v in attributes.items()}
        data["normals"] = np.zeros((0, 3), dtype=np.float32)
        return SurfaceMesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), data)

    if len(positions) == 0:
        return empty()
    verts, faces = surface_nodes(positions, params, liquid_mask(attributes))
    verts = origin_of(positions, params) + params.grid_spacing * verts
    verts = smooth(verts, faces, params.smooth_iterations)
    verts, faces = decimate(verts, faces, params.decimate)
    if len(verts) == 0:
        return empty()
    faces = faces.astype(np.int64)
    data = interpolate(verts, positions, attributes, params.reach())
    data["normals"] = vertex_normals(verts, faces)
    return SurfaceMesh(verts, faces, data)


def vertex_normals(vertices, faces):
    """(V, 3) float32 unit vertex normals: the area-weighted mean of the faces' outward
    normals around each vertex."""
    v = np.asarray(vertices, dtype=np.float64)
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    # each face's normal onto its three vertices (bincount: 0.04 s for a 91k-triangle
    # dam-break mesh, np.add.at 0.06 s)
    corner = np.repeat(fn, 3, axis=0)
    n = np.stack([np.bincount(faces.ravel(), weights=corner[:, c], minlength=len(v))
                  for c in range(3)], axis=1)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return (n / np.where(length > 0, length, 1.0)).astype(np.float32)


def interpolate(points, positions, attributes, ir):
    """Carry particle attributes onto ``points``: float arrays (N,) or (N, k) as
    kernel-weighted means, integer arrays from the nearest particle."""
    from .implicit import nearest_and_weights

    if not attributes:
        return {}
    lo = np.minimum(positions.min(axis=0), points.min(axis=0)) - ir
    hi = np.maximum(positions.max(axis=0), points.max(axis=0)) + ir
    g, sg, ps = _particle_grid(positions, lo, hi, ir)
    order = sg.order
    arrays = {n: np.asarray(a) for n, a in attributes.items()}
    floats = [n for n, a in arrays.items() if a.dtype.kind == "f"]
    # one row per float component: (N,) -> 1 row, (N, k) -> k rows
    rows = [a.reshape(len(a), -1).T for a in (arrays[n] for n in floats)]
    fvals = (np.ascontiguousarray(np.concatenate(rows).astype(np.float64)[:, order])
             if rows else np.zeros((0, len(positions))))
    nearest, fout = nearest_and_weights(np.ascontiguousarray(points), ps[0], ps[1], ps[2],
                                        sg.cell_start, g.origin, g.cell, g.dims, ir, fvals)
    out, row = {}, 0
    for n, a in arrays.items():
        if a.dtype.kind == "f":
            k = int(np.prod(a.shape[1:], dtype=np.int64))
            vals = fout[row:row + k].T.reshape((len(points),) + a.shape[1:])
            out[n] = vals.astype(a.dtype)
            row += k
        else:
            out[n] = a[order][nearest]
    return out
