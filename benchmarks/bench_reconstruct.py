"""Surface reconstruction against splashsurf (issue: reconstruct, Speed), side by side.

splashsurf (PyPI ``pysplashsurf``, Rust; Loeschner et al.) is what a user would pick
instead. Both run on the same particles at the same marching-cubes cube size, in this
process, each warmed up once, and the median of ``--repeats`` runs is reported:

1. time per frame on the 40k-particle dam break (the last frame of ``--frames``, default
   ``out/dam_break/dam_break.h5`` from ``make demo``; without it a jittered 40k lattice block) at
   grid spacing s/2, and on a 33k-particle lattice sphere (s = 0.025 m) at s/4;
2. accuracy in particle spacings s against the true shape of lattice samples (the union
   of the particles' cells), each method measured against its own flat-surface offset
   (so only shape, not the global offset, is compared): a lattice sphere, an L-block and
   a notched block (error near the concave edges), and two spheres with one empty lattice
   row between them (components: 2 is right).

splashsurf's settings: particle radius s/2, smoothing length 2 radii (compact support
2 s, our influence radius), iso threshold 0.6, cube size in radii; "raw" is its
marching cubes alone, "+post" adds its mesh clean-up and 10 smoothing iterations.

    .venv/bin/pip install pysplashsurf   # or: pip install -e '.[bench]'
    .venv/bin/python benchmarks/bench_reconstruct.py [--repeats 5] [--frames run.h5]
"""

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from surface_helpers import (ball_sites, box_sites, components, l_shape, notch,  # noqa: E402
                             signed_distance_to_cells, two_spheres)

from sphpipe.surface.mesh import SurfaceMesh, SurfaceParams, reconstruct  # noqa: E402


def ours(p, s, dx, correction=True):
    m = reconstruct(p, SurfaceParams.from_spacing(s, grid_spacing=dx, correction=correction))
    return m.vertices, m.faces


def splash(p, s, dx, post=False):
    import pysplashsurf

    kw = dict(mesh_cleanup=True, mesh_smoothing_iters=10, mesh_smoothing_weights=True) if post else {}
    m, _ = pysplashsurf.reconstruction_pipeline(
        np.ascontiguousarray(p, dtype=np.float64), particle_radius=s / 2, smoothing_length=2.0,
        cube_size=dx / (s / 2), iso_surface_threshold=0.6, **kw)
    return np.asarray(m.mesh.vertices, dtype=np.float64), np.asarray(m.mesh.triangles, dtype=np.int64)


METHODS = {
    "sphpipe (corrected)": lambda p, s, dx: ours(p, s, dx, True),
    "sphpipe (f = 1)": lambda p, s, dx: ours(p, s, dx, False),
    "splashsurf raw": lambda p, s, dx: splash(p, s, dx, False),
    "splashsurf +post": lambda p, s, dx: splash(p, s, dx, True),
}


def timed(fn, repeats):
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def frame_particles(path):
    import h5py

    if path and Path(path).exists():
        with h5py.File(path, "r") as f:
            last = sorted(f["frames"], key=int)[-1]
            p = f["frames"][last]["position"][()].astype(np.float64)
            return p, float(f.attrs["particle_spacing"]), f"{path} frame {last}"
    s = 0.0054
    rng = np.random.default_rng(0)
    p = (box_sites((0, 0, 0), (54, 27, 27)) + rng.uniform(-0.1, 0.1, (39366, 3))) * s
    return p, s, "jittered 54 x 27 x 27 lattice block (no frame file)"


def flat_offset(method, s):
    """Height of a method's surface above the top layer of a 17 x 17 x 7 slab, in s."""
    sites = box_sites((-8, -8, -6), (9, 9, 1))
    v, _ = METHODS[method](np.ascontiguousarray(sites * s), s, s / 2)
    v = v / s
    top = v[(np.abs(v[:, 0]) < 3) & (np.abs(v[:, 1]) < 3) & (v[:, 2] > -1)]
    return float(np.median(top[:, 2]))


def accuracy(method, s, delta):
    """Errors (in s) of one method on the lattice shapes; delta = its flat offset - 1/2."""
    out = {}
    c = np.array([0.3, 0.1, 0.2])
    sites = ball_sites(7.0, c)
    v, _ = METHODS[method](np.ascontiguousarray((sites - c) * s), s, s / 2)
    r = np.linalg.norm(v, axis=1) / s
    expected = (3 * len(sites) / (4 * math.pi)) ** (1 / 3) + delta
    out["sphere max|dev|"] = float(np.abs(r - expected).max())
    out["sphere mean|dev|"] = float(np.abs(r - expected).mean())
    # the concave edges away from the blocks' ends (where they meet convex corners), and
    # the notch's convex rims for contrast
    sites, _ = l_shape()
    v, _ = METHODS[method](np.ascontiguousarray(sites * s), s, s / 2)
    v = v / s
    e = np.abs(signed_distance_to_cells(v, sites) - delta)
    k = (np.hypot(v[:, 0] - 5.5, v[:, 1] - 5.5) < 1.5) & (v[:, 2] > 0.5) & (v[:, 2] < 4.5)
    out["L-block concave mean"], out["L-block concave max"] = float(e[k].mean()), float(e[k].max())
    sites, _ = notch()
    v, _ = METHODS[method](np.ascontiguousarray(sites * s), s, s / 2)
    v = v / s
    e = np.abs(signed_distance_to_cells(v, sites) - delta)

    def near(x, z):
        return np.hypot(v[:, 0] - x, v[:, 2] - z) < 1.5

    k = (near(4.5, 3.5) | near(8.5, 3.5)) & (v[:, 1] > 1) & (v[:, 1] < 6)
    out["notch concave mean"], out["notch concave max"] = float(e[k].mean()), float(e[k].max())
    k = near(4.5, 7.5) | near(8.5, 7.5)
    out["notch convex rim mean"], out["notch convex rim max"] = float(e[k].mean()), float(e[k].max())
    for gap in (2, 3):
        sites, _ = two_spheres(gap)
        v, f = METHODS[method](np.ascontiguousarray(sites * s), s, s / 2)
        out[f"spheres gap {gap} parts"] = components(SurfaceMesh(v, f, {}))[0]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--frames", default=str(ROOT / "out" / "dam_break" / "dam_break.h5"))
    args = ap.parse_args()
    try:
        import pysplashsurf  # noqa: F401
    except ImportError:
        sys.exit("pysplashsurf is not installed: .venv/bin/pip install pysplashsurf")

    print("== time per frame (median of %d; seconds)" % args.repeats)
    p, s, what = frame_particles(args.frames)
    c = np.array([0.3, 0.1, 0.2])
    sph = (ball_sites(20.0, c) - c) * 0.025
    cases = [(f"{len(p)} particles, {what}, grid s/2", p, s, s / 2),
             (f"{len(sph)}-particle lattice sphere, s = 0.025 m, grid s/4", sph, 0.025, 0.025 / 4)]
    for title, pts, sp, dx in cases:
        print(f"-- {title}")
        res = {}
        for name in ("sphpipe (corrected)", "splashsurf raw", "splashsurf +post"):
            t, (v, f) = timed(lambda: METHODS[name](pts, sp, dx), args.repeats)
            res[name] = t
            print(f"   {name:22s} {t:7.3f} s   {len(f):8d} triangles")
        print(f"   ratio sphpipe / splashsurf raw: {res['sphpipe (corrected)'] / res['splashsurf raw']:.2f}"
              f"   / splashsurf +post: {res['sphpipe (corrected)'] / res['splashsurf +post']:.2f}")

    print("\n== accuracy in particle spacings against the lattice samples' true shape")
    s = 0.02
    rows = {}
    for name in METHODS:
        d = flat_offset(name, s)
        rows[name] = dict(accuracy(name, s, d - 0.5), **{"flat offset": d})
    keys = list(next(iter(rows.values())))
    print(f"   {'':24s}" + "".join(f"{n:>22s}" for n in rows))
    for k in keys:
        vals = [rows[n][k] for n in rows]
        print(f"   {k:24s}" + "".join(f"{v:22.3f}" if isinstance(v, float) else f"{v:22d}"
                                      for v in vals))


if __name__ == "__main__":
    main()
