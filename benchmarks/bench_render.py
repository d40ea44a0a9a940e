"""Render time per 1280x720 frame of a 100k-triangle mesh, and the start-up cost of the first frame.

A closed, bumpy, triangulated sphere (``--triangles``, default 100,000) with per-vertex
temperature, phase and object_id is written as ``--frames`` PLY copies (moved a little
and re-coloured from frame to frame) and rendered by ``render_meshes`` in fresh
subprocesses, so that imports, the window probe and window creation all count:

1. start-up: a folder with one mesh; wall time from spawning ``python -c`` to the first
   PNG written (os.replace done), split into interpreter start, imports, reading meshes
   and settings, ``configure()`` (the EGL/OSMesa probe in a child process), creating the
   Canvas (PyVista import, Plotter) and drawing/saving the frame;
2. steady: a folder with ``--frames`` meshes; per-frame time between ``progress`` calls
   (each called after its PNG is written), median over frames 2..N; split into mesh
   read (meshio), draw (PolyData, add_mesh), image (render, screenshot) and PNG write.

Both are repeated ``--repeats`` times; the table gives medians and min..max.

    .venv/bin/python benchmarks/bench_render.py [--resolution 1280x720] [--frames 10] [--repeats 3]

Timings depend heavily on the OpenGL renderer (printed): Mesa's llvmpipe is CPU-bound.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TARGET = 0.1  # s per 1280 x 720 frame of a 100k-triangle mesh in steady batch (issue 17)

CHILD = r"""
import json, os, sys, time
t_start = time.time()
from sphpipe.render import images, offscreen
t_imported = time.time()
events, ticks, info = [], [], {}
def wrap(obj, name, tag):
    f = getattr(obj, name)
    def timed(*a, **k):
        t = time.time()
        r = f(*a, **k)
        events.append((tag, t, time.time()))
        if tag == "canvas":
            info["canvas"] = a[0]
        return r
    setattr(obj, name, timed)
wrap(offscreen, "configure", "configure")
wrap(images, "read_mesh", "read")
wrap(images.Canvas, "__init__", "canvas")
wrap(images.Canvas, "draw", "draw")
wrap(images.Canvas, "image", "image")
wrap(images, "write_png", "png")
def progress(done, total):
    ticks.append(time.time())
    if done == total and "canvas" in info:  # after the last frame's timing: renderer name
        caps = info.pop("canvas").p.ren_win.ReportCapabilities()
        info["renderer"] = next((l.split(":", 1)[1].strip() for l in caps.splitlines()
                                 if "renderer string" in l), "?")
w, h = map(int, sys.argv[3].split("x"))
images.render_meshes(sys.argv[1], sys.argv[2], force=True, progress=progress,
                     color_by=sys.argv[4], resolution=(w, h))
print("RESULT", json.dumps(dict(start=t_start, imported=t_imported, events=events,
      ticks=ticks, renderer=info.get("renderer", "?"),
      window=os.environ.get("VTK_DEFAULT_OPENGL_WINDOW"))), flush=True)
"""


def bumpy_sphere(triangles):
    """Closed triangulated sphere of about ``triangles`` faces (F = 2 T (P - 2)), radius
    0.1 m with small bumps so the shading varies: (vertices, faces)."""
    import pyvista as pv

    t = max(8, round((triangles / 1.6) ** 0.5))
    p = max(4, round(triangles / (2 * t)) + 2)
    s = pv.Sphere(radius=0.1, theta_resolution=t, phi_resolution=p).triangulate()
    v = np.asarray(s.points, dtype=float)
    th, ph = np.arctan2(v[:, 1], v[:, 0]), np.arccos(np.clip(v[:, 2] / 0.1, -1, 1))
    v *= (1.0 + 0.04 * np.sin(6 * th) * np.sin(5 * ph))[:, None]
    return v, s.faces.reshape(-1, 4)[:, 1:].astype(np.int64)


def write_frames(folder, v, f, n):
    """``n`` PLY frames of the mesh, moved along x and warmed a little each frame."""
    from sphpipe.io.meshes import write_mesh
    from sphpipe.surface.mesh import SurfaceMesh, vertex_normals

    os.makedirs(folder, exist_ok=True)
    for k in range(n):
        pts = v + np.array([0.004 * k, 0.0, 0.001 * k])
        data = {"temperature": 288.0 + 100.0 * (v[:, 2] + 0.1) + 0.5 * k,
                "phase": (v[:, 2] > 0.03).astype(np.int32),
                "object_id": (v[:, 0] > 0).astype(np.int32),
                "normals": vertex_normals(v, f)}  # as sphpipe reconstruct writes them
        write_mesh(os.path.join(folder, f"frame_{k:06d}.ply"), SurfaceMesh(pts, f, data), "ply")


def run_child(mesh_dir, out_dir, resolution, color_by):
    """Render ``mesh_dir`` in a fresh interpreter: (spawn time, wall to exit, its record)."""
    shutil.rmtree(out_dir, ignore_errors=True)
    t0 = time.time()
    r = subprocess.run([sys.executable, "-c", CHILD, str(mesh_dir), str(out_dir), resolution,
                        color_by], capture_output=True, text=True)
    wall = time.time() - t0
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    if r.returncode != 0 or not lines:
        sys.exit(f"render child failed (exit {r.returncode}):\n{r.stderr[-3000:]}")
    return t0, wall, json.loads(lines[-1][7:])


def first(rec, tag):
    return next(e for e in rec["events"] if e[0] == tag)


def startup(t0, wall, rec):
    """Phases of the one-mesh run, in seconds, from the spawn time t0."""
    conf, canvas, png = first(rec, "configure"), first(rec, "canvas"), first(rec, "png")
    return {"interpreter start": rec["start"] - t0,
            "imports (sphpipe.render)": rec["imported"] - rec["start"],
            "read meshes, settings": conf[1] - rec["imported"],
            "configure() probe": conf[2] - conf[1],
            "Canvas (pyvista, Plotter)": canvas[2] - canvas[1],
            "draw + image + PNG": png[2] - canvas[2],
            "TOTAL spawn -> first PNG": png[2] - t0,
            "whole process (to exit)": wall}


def steady(rec):
    """Medians over frames 2..N of the per-frame time and of its parts, in seconds."""
    ticks = rec["ticks"]  # ticks[0]: before the loop; ticks[i]: after frame i's PNG
    out = {"per frame (progress to progress)":
           statistics.median(np.diff(ticks)[1:])}
    for tag, label in (("read", "  mesh read (meshio)"), ("draw", "  draw (add_mesh)"),
                       ("image", "  image (render, screenshot)"), ("png", "  PNG write")):
        per = [sum(e[2] - e[1] for e in rec["events"] if e[0] == tag and a <= e[1] < b)
               for a, b in zip(ticks[1:-1], ticks[2:])]
        out[label] = statistics.median(per)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", default="1280x720", help="WIDTHxHEIGHT, even sizes")
    ap.add_argument("--frames", type=int, default=10, help="frames in the steady run (>= 3)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--triangles", type=int, default=100_000)
    ap.add_argument("--color-by", default="temperature", choices=("temperature", "phase", "object"))
    args = ap.parse_args()
    if args.frames < 3:
        sys.exit("--frames must be >= 3 (frames 2..N are the steady ones)")
    tmp = Path(tempfile.mkdtemp(prefix="sphpipe-bench-render-"))
    try:
        v, f = bumpy_sphere(args.triangles)
        write_frames(tmp / "one", v, f, 1)
        write_frames(tmp / "many", v, f, args.frames)
        size = os.path.getsize(tmp / "one" / "frame_000000.ply") / 1e6
        ups, sts, rec = [], [], None
        for _ in range(args.repeats):
            ups.append(startup(*run_child(tmp / "one", tmp / "png1", args.resolution,
                                          args.color_by)))
            _, _, rec = run_child(tmp / "many", tmp / "pngN", args.resolution, args.color_by)
            sts.append(steady(rec))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    print(f"mesh: {len(f)} triangles, {len(v)} vertices, closed bumpy sphere, "
          f"PLY {size:.1f} MB; colour by {args.color_by}")
    print(f"resolution: {args.resolution}; window: {rec['window']}; renderer: {rec['renderer']}")
    print(f"cpus: {os.cpu_count()}; {args.repeats} repeats, each in fresh subprocesses")

    def table(title, rows):
        print(f"\n{title:38s} {'median':>9s}   {'min .. max':>17s}")
        for k in rows[0]:
            xs = [r[k] for r in rows]
            print(f"{k:38s} {statistics.median(xs):8.3f}s   "
                  f"{min(xs):7.3f} .. {max(xs):7.3f}")

    table("start-up, one-mesh folder", ups)
    table(f"steady, frames 2..{args.frames} of {args.frames}", sts)
    per = statistics.median(s["per frame (progress to progress)"] for s in sts)
    print(f"\nsteady rate: {1.0 / per:.2f} frames/s; first frame costs "
          f"{statistics.median(u['TOTAL spawn -> first PNG'] for u in ups) / per:.1f} steady frames")
    verdict = "met" if per <= TARGET else f"missed by {per / TARGET:.1f}x"
    print(f"steady per-frame time {per:.3f} s against the target {TARGET} s "
          f"(issue 17, 1280x720, 100k triangles): {verdict}")


if __name__ == "__main__":
    main()
