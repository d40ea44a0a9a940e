"""The camera (render/camera.py): presets, turns and distances, the fit that keeps a sheet
of liquid whole and leaves isolated drops out, the floor under drops fixed outside the
tank, and liquids drawn see-through over a solid under their surface."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from sphpipe.render.camera import (PRESETS, CameraSpec, angles_of, coherent_extent,
                                   fit_camera, resolve_camera)

RES = (320, 240)
BOX = (np.array([0.0, 0.0, 0.0]), np.array([0.4, 0.1, 0.2]))


def in_view(camera, resolution, points, view_angle=30.0):
    """(N,) bool: which ``points`` lie in front of ``camera`` and inside its picture
    (VTK's perspective: ``view_angle`` vertical, the width by the aspect ratio)."""
    pos, focal, up = (np.asarray(c, dtype=float) for c in camera)
    f = (focal - pos) / np.linalg.norm(focal - pos)
    u = up - np.dot(up, f) * f
    u /= np.linalg.norm(u)
    r = np.cross(f, u)
    d = np.asarray(points, dtype=float) - pos
    z = d @ f
    t = math.tan(math.radians(view_angle) / 2.0)
    x, y = (d @ r) / z, (d @ u) / z
    return (z > 0) & (np.abs(y) <= t) & (np.abs(x) <= t * resolution[0] / resolution[1])


def _corners(box):
    lo, hi = box
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


# ----------------------------------------------------------------------------- presets

@pytest.mark.parametrize("preset, azimuth, elevation", [
    ("front", 0.0, 10.0), ("side", 90.0, 10.0), ("top", None, 90.0),
    ("oblique", 19.29, 27.43)])
def test_each_preset_looks_from_its_direction_and_shows_the_box(preset, azimuth, elevation):
    cam = resolve_camera(CameraSpec(preset=preset), BOX, RES)
    az, el = angles_of(np.subtract(cam[0], cam[1]))
    assert el == pytest.approx(elevation, abs=0.01)
    if azimuth is not None:
        assert az == pytest.approx(azimuth, abs=0.01)
    np.testing.assert_allclose(cam[1], 0.5 * (BOX[0] + BOX[1]))
    assert in_view(cam, RES, _corners(BOX)).all()
    if preset == "top":  # looking straight down: +y is up in the image
        np.testing.assert_allclose(cam[2], (0.0, 1.0, 0.0), atol=1e-12)


def test_the_oblique_preset_is_the_earlier_fit():
    """The default view is the camera every image had before presets: goldens kept."""
    assert resolve_camera(CameraSpec(), BOX, RES) == fit_camera(BOX, RES)


def test_azimuth_elevation_and_distance_turn_the_fitted_view():
    front = CameraSpec(preset="front")
    turned = resolve_camera(CameraSpec(preset="front", azimuth=90.0), BOX, RES)
    side = resolve_camera(CameraSpec(preset="side"), BOX, RES)
    np.testing.assert_allclose(turned, side, atol=1e-12)
    up = resolve_camera(CameraSpec(preset="front", elevation=35.0), BOX, RES)
    assert angles_of(np.subtract(up[0], up[1]))[1] == pytest.approx(45.0)
    assert in_view(up, RES, _corners(BOX)).all()  # refitted along the new direction
    over = resolve_camera(CameraSpec(preset="front", elevation=200.0), BOX, RES)
    assert angles_of(np.subtract(over[0], over[1]))[1] == pytest.approx(90.0)
    far = resolve_camera(CameraSpec(preset="front", distance=3.0), BOX, RES)
    near = resolve_camera(front, BOX, RES)
    assert np.linalg.norm(np.subtract(far[0], far[1])) == pytest.approx(3.0)
    np.testing.assert_allclose(np.subtract(far[0], far[1]) / 3.0,
                               np.subtract(near[0], near[1])
                               / np.linalg.norm(np.subtract(near[0], near[1])))


def test_a_given_position_is_turned_about_the_focal_point():
    spec = CameraSpec(position=(0.2, -1.0, 0.1), focal_point=(0.2, 0.05, 0.1))
    cam = resolve_camera(spec, BOX, RES)
    assert cam[:2] == ((0.2, -1.0, 0.1), (0.2, 0.05, 0.1))
    back = resolve_camera(CameraSpec(position=spec.position, focal_point=spec.focal_point,
                                     azimuth=180.0), BOX, RES)
    np.testing.assert_allclose(back[0], (0.2, 1.1, 0.1), atol=1e-12)
    closer = resolve_camera(CameraSpec(position=spec.position, distance=0.5), BOX, RES)
    np.testing.assert_allclose(closer[1], 0.5 * (BOX[0] + BOX[1]))  # the action's centre
    assert np.linalg.norm(np.subtract(closer[0], closer[1])) == pytest.approx(0.5)


def test_a_focal_point_alone_keeps_the_fit_around_it():
    cam = resolve_camera(CameraSpec(preset="front", focal_point=(0.0, 0.0, 0.0)), BOX, RES)
    assert cam[1] == (0.0, 0.0, 0.0)
    assert in_view(cam, RES, _corners(BOX)).all()


# ----------------------------------------------------------------------------- the fit

S = 0.01


def _lattice(lo, n):
    idx = np.stack(np.meshgrid(*(np.arange(k) for k in n), indexing="ij"), -1).reshape(-1, 3)
    return np.asarray(lo) + idx * S


def _run_up(top):
    """A bulk of 6,000 points and a sheet one point thick and two wide on its +x side
    rising to ``top`` (m); z fastest, so that consecutive points are neighbours."""
    bulk = _lattice((0.0, 0.0, 0.0), (60, 10, 10))
    rows = int(round((top - 0.1) / S))
    sheet = _lattice((0.6, 0.04, 0.1), (1, 2, rows)) if rows > 0 else np.zeros((0, 3))
    return bulk, sheet


DROPS = np.array([[1.8, 0.05, 0.01], [1.8, 0.05, 0.02], [-0.9, 0.4, 0.01],
                  [-0.9, 0.41, 0.01], [0.2, 0.05, 1.8], [0.21, 0.05, 1.8]])


def _write_sequence(folder):
    """Three frames of a run-up as meshes (vertices: the points; faces joining
    consecutive points): the bulk alone, the sheet half up, the sheet 0.7 m up with
    drops far away. Returns the last frame's sheet and the drops."""
    from sphpipe.io.meshes import write_mesh
    from sphpipe.surface.mesh import SurfaceMesh

    os.makedirs(folder, exist_ok=True)
    for k, (top, drops) in enumerate(((0.1, False), (0.4, False), (0.7, True))):
        bulk, sheet = _run_up(top)
        pts = np.concatenate([bulk, sheet] + ([DROPS] if drops else []))
        n = len(bulk) + len(sheet)
        faces = np.stack([np.arange(n - 2), np.arange(1, n - 1), np.arange(2, n)], axis=1)
        write_mesh(os.path.join(folder, f"frame_{k:06d}.ply"),
                   SurfaceMesh(pts, faces, {"phase": np.zeros(len(pts), np.int8)}), "ply")
    return sheet


def test_a_sheet_far_above_the_bulk_stays_in_view_and_drops_do_not_widen_it(tmp_path):
    """The last frame's sheet (120 points, 2 % of them, 0.6 m above a 0.1 m bulk) lies
    inside the fitted camera's picture, every point of it; the drops of two points each,
    a metre and more away, are outside the fitted extent. The percentile fit of before
    (0.5th to 99.5th per axis) cut the sheet's top off: some of it left the picture."""
    from sphpipe.extent import extent_of
    from sphpipe.render.images import plan_meshes, read_mesh

    sheet = _write_sequence(str(tmp_path / "m"))
    plan = plan_meshes(str(tmp_path / "m"), str(tmp_path / "png"), resolution=RES)
    seen = in_view(plan.camera, RES, sheet)
    print(f"\nsheet points in view: {seen.sum()} of {len(sheet)}; fit {plan.key['fit']}")
    assert seen.all()
    lo, hi = (np.asarray(b) for b in plan.key["fit"])
    gap = np.linalg.norm(np.maximum(np.maximum(lo - DROPS, DROPS - hi), 0.0), axis=1)
    assert np.all(gap > 0.5), gap  # each drop more than 0.5 m outside the fitted box
    assert hi[2] == pytest.approx(sheet[:, 2].max()) and hi[0] == pytest.approx(0.6)
    # the floor still reaches everything drawn, the drops too
    flo, fhi = (np.asarray(b) for b in plan.key["extent"])
    assert np.all(flo <= DROPS.min(axis=0) + 1e-6) and np.all(fhi >= DROPS.max(axis=0) - 1e-6)
    # before: the percentile extent of each frame, as the sidecars held it
    boxes = [extent_of(read_mesh(str(tmp_path / "m" / f"frame_{k:06d}.ply"))[0])
             for k in range(3)]
    old = fit_camera((np.min([b[0] for b in boxes], axis=0),
                      np.max([b[1] for b in boxes], axis=0)), RES)
    print(f"before: {in_view(old, RES, sheet).sum()} of {len(sheet)} in view")
    assert not in_view(old, RES, sheet).all()


def test_clusters_are_kept_largest_first_until_they_hold_99_percent():
    rng = np.random.default_rng(1)
    blob = rng.uniform(0.0, 0.1, (990, 3))
    far = np.array([[5.0, 5.0, 5.0]] * 5 + [[-5.0, 0.0, 0.0]] * 5)
    lo, hi = coherent_extent(np.concatenate([blob, far]), 0.02)
    np.testing.assert_allclose((lo, hi), (blob.min(axis=0), blob.max(axis=0)))
    # two big clusters apart are both the action
    other = blob + [1.0, 0.0, 0.0]
    lo, hi = coherent_extent(np.concatenate([blob, other, far]), 0.02)
    np.testing.assert_allclose(hi, other.max(axis=0))
    # points a cell apart at most are one cluster, however long the chain
    chain = np.stack([np.arange(500) * 0.019, np.zeros(500), np.zeros(500)], axis=1)
    lo, hi = coherent_extent(np.concatenate([chain, [[0.0, 0.0, 3.0]]]), 0.02)
    assert hi[0] == pytest.approx(chain[-1, 0]) and hi[2] == 0.0


def test_spray_of_many_drops_is_not_framed_however_much_of_it_there_is():
    """A splashing dam break's spray: 400 drops of 2 points each (7.4 % of the points,
    more than the 1 % the largest clusters leave out) scattered up to 2 m above a
    0.1 m bulk. Each drop holds under DROP (0.5 %) of the points, so none is framed:
    the extent is the bulk's (the demo's fit reached 1.9 m up and 0.66 m out before)."""
    from sphpipe.render.camera import DROP

    rng = np.random.default_rng(2)
    blob = rng.uniform(0.0, 0.1, (10000, 3))
    seeds = rng.uniform([-1.0, -1.0, 0.3], [1.0, 1.0, 2.0], (400, 3))
    spray = np.concatenate([seeds, seeds + 0.001])
    assert 2 / (len(blob) + len(spray)) < DROP and len(spray) / 10800 > 1 - 0.99
    lo, hi = coherent_extent(np.concatenate([blob, spray]), 0.02)
    np.testing.assert_allclose((lo, hi), (blob.min(axis=0), blob.max(axis=0)))
    # a second body of 1 % of the points (a falling cube) is framed with the bulk
    cube = rng.uniform(0.0, 0.05, (110, 3)) + [0.0, 0.0, 0.5]
    lo, hi = coherent_extent(np.concatenate([blob, cube, spray]), 0.02)
    assert hi[2] == pytest.approx(cube[:, 2].max())


# ----------------------------------------------------------------------------- settings

def _frame_file(path, render=""):
    import h5py

    from tiny_scene import TINY

    with h5py.File(path, "w") as f:
        f.attrs.update(scene=TINY + render, overrides="", particle_spacing=0.05,
                       container_min=[0.0, 0.0, 0.0], container_max=[0.3, 0.3, 0.3],
                       material_names=np.array(["water"], dtype=h5py.string_dtype()))
    return str(path)


def test_the_scene_camera_and_the_command_line_overrides(tmp_path):
    from sphpipe.render.settings import RenderError, settings_for

    h5 = _frame_file(tmp_path / "a.h5", '\n[render]\ncamera = "top"\nazimuth = 30.0\n'
                                         'distance = 2.0\nmovie_fps = 12.0\n')
    s = settings_for(h5)
    assert s.camera == CameraSpec(preset="top", azimuth=30.0, distance=2.0)
    assert s.movie_fps == 12.0
    s = settings_for(h5, elevation=-20.0, fps=5.0)  # the scene's camera, one part changed
    assert s.camera == CameraSpec(preset="top", azimuth=30.0, elevation=-20.0, distance=2.0)
    assert s.movie_fps == 5.0
    assert settings_for(h5, camera="side").camera == CameraSpec(preset="side")
    s = settings_for(h5, camera_position=(1.0, 2.0, 3.0))
    assert s.camera.position == (1.0, 2.0, 3.0) and s.camera.azimuth == 30.0
    assert set(PRESETS) == {"oblique", "front", "side", "top"}
    for bad, words in ((dict(camera="side", camera_position=(1.0, 2.0, 3.0)), "one of them"),
                       (dict(fps=0.0), "--fps"), (dict(distance=-1.0), "--distance"),
                       (dict(azimuth=float("nan")), "--azimuth"),
                       (dict(camera="aerial"), "--camera aerial")):
        with pytest.raises(RenderError, match=words):
            settings_for(h5, **bad)


def test_a_material_opacity_left_out_is_none_and_one_given_is_kept(tmp_path):
    """An opacity the scene leaves out lets the canvas choose (see-through over a solid);
    one it sets, 1 included, is the material's: opaque stays opaque."""
    import h5py

    from sphpipe.render.settings import settings_for

    h5 = _frame_file(tmp_path / "a.h5")
    assert settings_for(h5).materials == ((None, None),)
    with h5py.File(h5, "a") as f:
        f.attrs["scene"] = str(f.attrs["scene"]).replace(
            "[materials.water]", "[materials.water]\nopacity = 1.0", 1)
    assert settings_for(h5).materials == ((None, 1.0),)


# ----------------------------------------------------------------------------- the CLI

@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    d = tmp_path_factory.mktemp("camera")
    _write_sequence(str(d / "m"))
    return str(d / "m")


@pytest.mark.parametrize("args, words", [
    (["--camera-position", "1,2"], ["--camera-position 1,2", "X,Y,Z"]),
    (["--focal-point", "a,b,c"], ["--focal-point a,b,c", "X,Y,Z"]),
    (["--camera", "top", "--camera-position", "1,2,3"], ["--camera top", "one of them"]),
    (["--fps", "0"], ["--fps 0.0"]),
    (["--distance", "0"], ["--distance"]),
    (["--frames", "7:9"], ["--frames 7:9", "selects no"]),
    (["--frames", "1:x"], ["--frames 1:x", "START:STOP:STEP"]),
])
def test_bad_camera_frames_or_fps_is_one_line_exit_2(args, words, sequence, tmp_path):
    r = subprocess.run([sys.executable, "-m", "sphpipe.cli", "render", sequence, "-o", "png",
                        "--resolution", "64x48", *args], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in r.stderr
    for w in words:
        assert w in lines[0], lines[0]
    assert not (tmp_path / "png").exists() or not any(
        p.suffix == ".png" for p in (tmp_path / "png").iterdir())


def test_frames_choose_the_images_and_fps_the_movie(sequence, tmp_path):
    """`render --frames 1: --fps 8 --movie` draws frames 1 and 2 only, into a movie of two
    frames at 8 fps; a later render of frame 0 alone keeps their images."""
    import imageio.v3 as iio

    from sphpipe.render.images import render_meshes

    out = str(tmp_path / "png")
    r = render_meshes(sequence, out, movie=True, frames="1:", fps=8.0, resolution=(64, 48))
    assert [os.path.basename(p) for p in r["pngs"]] == ["frame_000001.png", "frame_000002.png"]
    assert sorted(n for n in os.listdir(out) if n.endswith(".png")) == [
        "frame_000001.png", "frame_000002.png"]
    assert len(list(iio.imiter(r["movie"]))) == 2
    assert iio.immeta(r["movie"])["fps"] == pytest.approx(8.0)
    r = render_meshes(sequence, out, frames="0", resolution=(64, 48))
    assert r["written"] == 1
    assert sorted(n for n in os.listdir(out) if n.endswith(".png")) == [
        f"frame_{k:06d}.png" for k in range(3)]


def test_the_camera_options_reach_the_image(sequence, tmp_path):
    """`render --camera top` and `--camera front` draw other pictures; the manifest holds
    the camera each resolved to."""
    import json

    shots = {}
    for preset in ("top", "front"):
        r = subprocess.run([sys.executable, "-m", "sphpipe.cli", "render", sequence, "-o",
                            preset, "--resolution", "64x48", "--camera", preset,
                            "--frames", "2", "--no-progress"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        with open(tmp_path / preset / "render.json") as fh:
            shots[preset] = json.load(fh)["settings"]["camera"]
    top, front = (np.subtract(shots[k][0], shots[k][1]) for k in ("top", "front"))
    assert angles_of(top)[1] == pytest.approx(90.0) and angles_of(front)[1] == pytest.approx(10.0)


def test_the_fit_is_of_the_frames_drawn_and_its_extents_are_cached(sequence, tmp_path,
                                                                   monkeypatch):
    """--frames 0 fits the camera to frame 0 alone (the bulk, no sheet); a second plan of
    the same meshes reads none of them (render.json holds each mesh's extents by its
    size and time), a changed mesh is read again."""
    import sphpipe.render.inputs as inputs
    from sphpipe.render.images import finish_render, plan_meshes, read_mesh

    out = str(tmp_path / "png")
    first = plan_meshes(sequence, str(tmp_path / "one"), frames="0", resolution=RES)
    every = plan_meshes(sequence, out, resolution=RES)
    assert first.key["fit"][1][2] < 0.11 < 0.6 < every.key["fit"][1][2]
    finish_render(every)  # the manifest, as render writes it after the images
    reads = []
    monkeypatch.setattr(inputs, "read_mesh", lambda p: reads.append(p) or read_mesh(p))
    again = plan_meshes(sequence, out, resolution=RES)
    assert reads == [] and again.key == every.key
    path = os.path.join(sequence, "frame_000001.ply")
    os.utime(path, ns=(os.stat(path).st_atime_ns, os.stat(path).st_mtime_ns + 10 ** 9))
    plan_meshes(sequence, out, resolution=RES)
    assert reads == [path]
