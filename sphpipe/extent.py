"""The bulk extent of a cloud of particles, in one place: the surface stage writes it into
each mesh's sidecar (``extent``) and the renderer fits its camera to it, so that neither
imports the other."""

import numpy as np


def extent_of(points):
    """(lo, hi) of the bulk of ``points`` (N, 3): the 0.5th and 99.5th percentiles along
    each axis, so that a few drops of spray do not shrink the action in the picture; the
    whole bounds for fewer than 200 points."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 200:
        return p.min(axis=0), p.max(axis=0)
    return np.percentile(p, 0.5, axis=0), np.percentile(p, 99.5, axis=0)
