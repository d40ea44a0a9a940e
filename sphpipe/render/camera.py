"""The camera: presets, turns and distances, the fit to the action, and what the action is.

A camera is asked for with a CameraSpec (the scene's ``[render]`` keys and the command
line's ``--camera``, ``--azimuth``, ``--elevation``, ``--distance``, ``--camera-position``,
``--focal-point``) and resolved against the sequence's extent by :func:`resolve_camera`.
Angles: the azimuth is measured about the z axis from the front (the camera on the -y
side, 0 degrees) towards +x (90 degrees: the camera on the +x side), counter-clockwise
seen from above; the elevation is the camera's height angle above the horizontal through
the focal point.

The extent the fit frames is :func:`coherent_extent`'s: the largest connected clusters of
the points (a sheet of liquid running up a wall is one cluster with the bulk), not a
percentile per axis, which cut off the top of any sheet and took a sheet's few hundred
particles for spray. No PyVista here.
"""

import dataclasses
import math

import numpy as np

VIEW_ANGLE = 30.0  # degrees, vertical: the canvas's camera and every fit to it

# the oblique view: from the front, a little from the right and above (the fit's
# direction before presets existed: kept as a vector, so its images stay the same)
OBLIQUE = (0.35, -1.0, 0.55)


def angles_of(direction):
    """(azimuth, elevation) in degrees of ``direction`` (from the focal point towards the
    camera)."""
    d = np.asarray(direction, dtype=float)
    return (math.degrees(math.atan2(d[0], -d[1])),
            math.degrees(math.atan2(d[2], math.hypot(d[0], d[1]))))


def direction_of(azimuth, elevation):
    """Unit vector from the focal point towards a camera at ``azimuth``, ``elevation``
    (degrees; elevation held within +-90)."""
    a = math.radians(azimuth)
    e = math.radians(min(max(elevation, -90.0), 90.0))
    return np.array([math.sin(a) * math.cos(e), -math.cos(a) * math.cos(e), math.sin(e)])


# preset -> (azimuth, elevation) in degrees
PRESETS = {"oblique": angles_of(OBLIQUE), "front": (0.0, 10.0), "side": (90.0, 10.0),
           "top": (0.0, 90.0)}


@dataclasses.dataclass(frozen=True)
class CameraSpec:
    """What camera to use (lengths in m, angles in degrees).

    preset : 'oblique', 'front', 'side' or 'top': the fitted view's direction.
    position : camera position, or None (fitted along the preset's direction).
    focal_point : the point looked at, or None (the centre of the action's extent).
    view_up : the image's up direction (a view along it takes the horizontal direction
        the camera faces instead).
    azimuth, elevation : turns from the preset's (or the position's) view about the
        focal point (module docstring).
    distance : camera distance from the focal point, or None (fitted, or the position's).
    """

    preset: str = "oblique"
    position: tuple | None = None
    focal_point: tuple | None = None
    view_up: tuple = (0.0, 0.0, 1.0)
    azimuth: float = 0.0
    elevation: float = 0.0
    distance: float | None = None


def fit_camera(bounds, resolution, view_up=(0.0, 0.0, 1.0), direction=OBLIQUE,
               view_angle=VIEW_ANGLE, margin=0.08, centre=None):
    """Camera (position, focal point, view up) that shows the box ``bounds`` (lo, hi) whole.

    Looks at ``centre`` (default: the box centre) from ``direction``, as close as lets
    every corner of the box lie inside the picture with ``margin`` (a share of the
    half-width and half-height) to spare. ``view_angle`` is VTK's, vertical.
    """
    lo, hi = (np.asarray(b, dtype=float) for b in bounds)
    centre = 0.5 * (lo + hi) if centre is None else np.asarray(centre, dtype=float)
    d = np.asarray(direction, dtype=float)
    d /= np.linalg.norm(d)
    up = np.asarray(view_up, dtype=float)
    up = up - np.dot(up, d) * d
    up /= np.linalg.norm(up)
    right = np.cross(up, d)
    w, h = resolution
    tan_v = np.tan(np.radians(view_angle) / 2.0) * (1.0 - margin)
    tan_h = np.tan(np.radians(view_angle) / 2.0) * w / h * (1.0 - margin)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])]) - centre
    ahead = corners @ d
    dist = np.max(np.maximum(ahead + np.abs(corners @ right) / tan_h,
                             ahead + np.abs(corners @ up) / tan_v))
    dist = max(float(dist), 1e-9, 1.01 * float(np.max(ahead)))
    pos = centre + d * dist
    return (tuple(map(float, pos)), tuple(map(float, centre)), tuple(map(float, up)))


def _up_for(direction, view_up, azimuth):
    """``view_up``, or where the view runs along it (a top view) the horizontal
    direction the camera faces at ``azimuth``."""
    up = np.asarray(view_up, dtype=float)
    up = up / np.linalg.norm(up)
    if abs(float(np.dot(up, direction))) > 0.999:
        a = math.radians(azimuth)
        return (-math.sin(a), math.cos(a), 0.0)
    return tuple(map(float, up))


def resolve_camera(spec, extent, resolution):
    """(position, focal point, view up) of CameraSpec ``spec`` for the action's
    ``extent`` (lo, hi): a given position turned by the azimuth and elevation about the
    focal point, or the preset's direction so turned and fitted to the extent."""
    lo, hi = (np.asarray(b, dtype=float) for b in extent)
    focal = (0.5 * (lo + hi) if spec.focal_point is None
             else np.asarray(spec.focal_point, dtype=float))
    if spec.position is not None:
        off = np.asarray(spec.position, dtype=float) - focal
        r = float(np.linalg.norm(off))
        if not r > 0:
            from .settings import RenderError

            raise RenderError("the camera position is the focal point: give another "
                              "camera_position or focal_point")
        if spec.azimuth or spec.elevation:
            az, el = angles_of(off)
            d = direction_of(az + spec.azimuth, el + spec.elevation)
        else:
            d, az = off / r, angles_of(off)[0]
        dist = spec.distance or r
        pos = focal + d * dist
        return (tuple(map(float, pos)), tuple(map(float, focal)),
                _up_for(d, spec.view_up, az))
    az, el = PRESETS[spec.preset]
    if spec.preset == "oblique" and not (spec.azimuth or spec.elevation):
        d = np.asarray(OBLIQUE, dtype=float) / np.linalg.norm(OBLIQUE)
    else:
        az, el = az + spec.azimuth, el + spec.elevation
        d = direction_of(az, el)
    up = _up_for(d, spec.view_up, az)
    pos, focal, up = fit_camera((lo, hi), resolution, view_up=up, direction=d,
                                centre=spec.focal_point)
    if spec.distance:
        pos = tuple(map(float, np.asarray(focal) + d * spec.distance))
    return pos, focal, up


# ----------------------------------------------------------------------------- the action

KEEP = 0.99  # share of the points the kept clusters cover
# a cluster with fewer of the points than this share is a drop, never framed: spray is
# many drops, together more than 1 - KEEP of the points in a splashing dam break
DROP = 0.005


def coherent_extent(points, cell, keep=KEEP, drop=DROP):
    """(lo, hi) of the largest connected clusters of ``points`` (N, 3) that together hold
    ``keep`` of them, each holding at least ``drop`` of them (the largest always): the
    action without its isolated drops; None without points.

    Points are binned into cubic cells ``cell`` wide (a couple of particle spacings);
    occupied cells that touch (26 neighbours) form a cluster, so points closer than a
    cell are always in one. Clusters are taken largest first until they hold ``keep`` of
    the points: a sheet of liquid rising from the bulk is part of the bulk's cluster and
    stays whole in the fit, drops of a few particles apart from it are left out.
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) == 0:
        return None
    lo0 = p.min(axis=0)
    span = p.max(axis=0) - lo0
    # at most 2^20 cells a side, so that a cell's key fits in 63 bits
    cell = max(float(cell), float(span.max()) / 2.0 ** 20, 1e-12)
    ijk = np.floor((p - lo0) / cell).astype(np.int64) + 1  # a margin of one cell
    dims = ijk.max(axis=0) + 2
    keys, inverse, counts = np.unique((ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2],
                                      return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    if len(keys) > 1:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        c = np.stack([keys // (dims[1] * dims[2]), keys // dims[2] % dims[1],
                      keys % dims[2]], axis=1)
        rows, cols = [], []
        for off in _HALF_NEIGHBOURS:
            n = c + off
            nk = (n[:, 0] * dims[1] + n[:, 1]) * dims[2] + n[:, 2]
            at = np.minimum(np.searchsorted(keys, nk), len(keys) - 1)
            hit = keys[at] == nk
            rows.append(np.flatnonzero(hit))
            cols.append(at[hit])
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        graph = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)),
                           shape=(len(keys), len(keys)))
        _, label = connected_components(graph, directed=False)
    else:
        label = np.zeros(1, dtype=np.int64)
    size = np.bincount(label, weights=counts)
    order = np.argsort(-size, kind="stable")
    covered = np.cumsum(size[order])
    taken = order[:int(np.searchsorted(covered, keep * len(p) - 1e-9)) + 1]
    taken = taken[(size[taken] >= drop * len(p)) | (taken == order[0])]
    chosen = np.isin(label, taken)[inverse]
    q = p[chosen]
    return q.min(axis=0), q.max(axis=0)


# the 13 of a cell's 26 neighbours with a larger key: each touching pair once
_HALF_NEIGHBOURS = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1)
                             for k in (-1, 0, 1) if (i, j, k) > (0, 0, 0)], dtype=np.int64)

