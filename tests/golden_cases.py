"""The golden-image cases: small fixed inputs and how each is drawn.

Shared by ``tests/test_render.py`` (which compares) and ``make golden`` (which runs
``python tests/golden_cases.py`` to regenerate ``tests/golden/*.png`` on purpose; nothing
regenerates them silently). Every case renders at 320 x 240 to keep the suite quick.
"""

import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
GOLDEN = os.path.join(HERE, "golden")
RES = (320, 240)


def hot_cold_block():
    """A 10 x 6 x 4 lattice block (s = 0.02 m) reconstructed, 350 K at x < 0.1 m, 250 K
    beyond; phase 0 at the bottom half, 1 at the top; object 0 and 1 by the same halves."""
    from sphpipe.surface.mesh import SurfaceParams, reconstruct

    s = 0.02
    idx = np.array(np.meshgrid(np.arange(10), np.arange(6), np.arange(4), indexing="ij"))
    p = idx.reshape(3, -1).T * s
    attrs = {"temperature": np.where(p[:, 0] < 0.09, 350.0, 250.0).astype(np.float32),
             "phase": (p[:, 2] > 0.03).astype(np.int8),
             "object_id": (p[:, 0] >= 0.09).astype(np.int32)}
    return reconstruct(p, SurfaceParams.from_spacing(s), attrs)


def write_case_meshes(folder):
    """The block as frame_000000.ply in ``folder`` (no sidecar: default settings)."""
    from sphpipe.io.meshes import write_mesh

    os.makedirs(folder, exist_ok=True)
    write_mesh(os.path.join(folder, "frame_000000.ply"), hot_cold_block(), "ply")
    return folder


def rotate_camera(camera, degrees):
    """The camera turned by ``degrees`` about the vertical through its focal point."""
    pos, focal, up = (np.asarray(c, dtype=float) for c in camera)
    a = math.radians(degrees)
    r = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    return (tuple(focal + r @ (pos - focal)), tuple(focal), tuple(up))


CASES = {"block_temperature": dict(color_by="temperature", temperature_range=(250.0, 350.0)),
         "block_phase": dict(color_by="phase"),
         "block_object": dict(color_by="object"),
         # the camera presets (render --camera), coloured by phase
         "block_front": dict(color_by="phase", camera="front"),
         "block_side": dict(color_by="phase", camera="side"),
         "block_top": dict(color_by="phase", camera="top")}


def render_case(name, mesh_dir, out_dir, camera_turn=0.0):
    """Render case ``name`` from the meshes in ``mesh_dir``; returns the PNG path."""
    import dataclasses

    from sphpipe.render import images

    opts = dict(CASES[name], resolution=RES)
    if camera_turn:
        base = images.settings_for(None, **opts)
        frames = images.mesh_sequence(mesh_dir)
        pts = images.read_mesh(frames[0][0])[0]
        cam = images.fit_camera((pts.min(axis=0), pts.max(axis=0)), RES)
        pos, focal, up = rotate_camera(cam, camera_turn)
        settings = dataclasses.replace(base, camera=images.CameraSpec(
            position=pos, focal_point=focal, view_up=up))
        r = images.render_sequence(frames, lambda ps: [images.read_mesh(p) + ("mesh",)
                                                       for p in ps],
                                   out_dir, settings, signature=images.file_signature,
                                   extent=(pts.min(axis=0), pts.max(axis=0)))
        return r["pngs"][0]
    return images.render_meshes(mesh_dir, out_dir, force=True, **opts)["pngs"][0]


# one coarse scene end to end: a warm and a cold block of water slump into each other
SCENE = """\
name = "warm_cold"

[simulation]
duration = 0.1
fps = 40
particle_spacing = 0.02

[container]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.2, 0.2]
open_top = true

[materials.water]
rest_density = 1000.0
gas_constant = 100.0

[[objects]]
name = "warm"
shape = "box"
material = "water"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.1]
temperature = 300.0

[[objects]]
name = "cold"
shape = "box"
material = "water"
min = [0.12, 0.0, 0.0]
max = [0.18, 0.06, 0.06]
temperature = 270.0

[render]
resolution = [320, 240]
"""
SCENE_FRAMES = 5


def run_scene(folder):
    """``sphpipe run`` of SCENE into ``folder`` in a child process; returns the result."""
    import subprocess

    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "warm_cold.toml"), "w", encoding="utf-8") as fh:
        fh.write(SCENE)
    return subprocess.run([sys.executable, "-m", "sphpipe.cli", "run", "warm_cold.toml", "-o",
                           "out"], cwd=folder, capture_output=True, text=True, timeout=600)


def scene_png(folder):
    return os.path.join(folder, "out", "png", f"frame_{SCENE_FRAMES - 1:06d}.png")


def clip_png(folder):
    """The last frame of the scene run in ``folder`` drawn as a cut-away view (render
    --clip: the half nearest the camera cut off, the particles on the cut drawn) into
    out/png_clip; returns its path."""
    from sphpipe.render.images import render_meshes

    out = os.path.join(folder, "out", "png_clip")
    r = render_meshes(os.path.join(folder, "out", "meshes"), out, clip=True, force=True)
    return r["pngs"][-1]


if __name__ == "__main__":  # make golden
    import shutil
    import tempfile

    sys.path.insert(0, os.path.dirname(HERE))
    tmp = tempfile.mkdtemp()
    try:
        meshes = write_case_meshes(os.path.join(tmp, "meshes"))
        os.makedirs(GOLDEN, exist_ok=True)
        for name in CASES:
            png = render_case(name, meshes, os.path.join(tmp, name))
            shutil.copyfile(png, os.path.join(GOLDEN, f"{name}.png"))
            print(f"wrote tests/golden/{name}.png")
        r = run_scene(os.path.join(tmp, "scene"))
        if r.returncode:
            sys.exit(r.stderr)
        shutil.copyfile(scene_png(os.path.join(tmp, "scene")),
                        os.path.join(GOLDEN, "scene_warm_cold.png"))
        print("wrote tests/golden/scene_warm_cold.png")
        shutil.copyfile(clip_png(os.path.join(tmp, "scene")),
                        os.path.join(GOLDEN, "scene_warm_cold_clip.png"))
        print("wrote tests/golden/scene_warm_cold_clip.png")
    finally:
        shutil.rmtree(tmp)
