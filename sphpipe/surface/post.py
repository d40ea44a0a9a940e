"""Optional clean-up of a reconstructed mesh: Taubin smoothing and quadric decimation.

Both are done by well-kept libraries rather than by hand:

- smoothing: ``trimesh.smoothing.filter_taubin`` (Taubin 1995, lambda|mu), which shrinks
  far less than plain Laplacian smoothing; it moves vertices only, so the vertex
  attributes stay attached;
- decimation: ``fast_simplification.simplify`` (Garland & Heckbert 1997 quadric error
  metrics, the Fast-Quadric-Mesh-Simplification C++ code that PyVista uses too). It makes
  new vertices, so the attributes are interpolated again from the particles.

Both are off by default: the raw marching-cubes mesh is what the tests measure.
"""

import numpy as np


def smooth(vertices, faces, iterations, lamb=0.5, mu=0.53):
    """Taubin-smoothed copy of ``vertices`` (V, 3); ``iterations`` >= 0 (0: unchanged).

    lamb, mu: the two step sizes (trimesh's ``lamb`` and ``nu``); mu slightly above lamb
    gives the band-pass that keeps the volume (Taubin 1995).
    """
    if iterations <= 0 or len(faces) == 0:
        return vertices
    import trimesh
    from trimesh.smoothing import filter_taubin

    m = trimesh.Trimesh(np.array(vertices, dtype=np.float64), np.asarray(faces), process=False)
    filter_taubin(m, lamb=lamb, nu=mu, iterations=int(iterations))
    return np.asarray(m.vertices)


def decimate(vertices, faces, reduction):
    """(vertices, faces) with about ``reduction`` (in [0, 1)) of the triangles removed."""
    if reduction <= 0.0 or len(faces) < 8:
        return vertices, faces
    import fast_simplification

    v, f = fast_simplification.simplify(np.asarray(vertices, dtype=np.float64),
                                        np.asarray(faces, dtype=np.int64),
                                        target_reduction=float(reduction))
    return np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)
