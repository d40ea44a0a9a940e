"""`sphpipe render`: golden images, colouring, the movie, and the off-screen set-up.

Golden images (tests/golden/*.png, regenerated only by ``make golden``) are compared with
``pyvista.compare_images`` (mean absolute pixel error after VTK's image difference).
Threshold 5, from measurement at 320 x 240 on this machine's Mesa llvmpipe: the same input
rendered in a second process gives 0.0; turning the camera by 0.25 degrees gives 27, by
1 degree 183 (and 10 degrees 2333). So a threshold of 5 passes a re-render anywhere the
renderer is the same and fails a one-degree camera change by a factor of 36.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

import golden_cases as g

pv = pytest.importorskip("pyvista")

THRESHOLD = 5.0


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    return g.write_case_meshes(str(tmp_path_factory.mktemp("render") / "meshes"))


def _image(path):
    import imageio.v3 as iio

    return iio.imread(path)[..., :3].astype(int)


def _object_mask(img):
    """Pixels that are not the white background."""
    return np.abs(img - 255).sum(axis=2) > 30


@pytest.mark.parametrize("name", list(g.CASES))
def test_matches_its_golden_image(name, meshes, tmp_path):
    png = g.render_case(name, meshes, str(tmp_path / name))
    golden = os.path.join(g.GOLDEN, f"{name}.png")
    assert os.path.exists(golden), "run `make golden` once and commit tests/golden/"
    err = pv.compare_images(golden, png)
    print(f"\n{name}: compare_images = {err:.2f} (threshold {THRESHOLD})")
    assert err <= THRESHOLD


def test_same_input_in_another_process_passes_and_one_degree_fails(meshes, tmp_path):
    here = g.render_case("block_temperature", meshes, str(tmp_path / "a"))
    code = ("import sys; sys.path.insert(0, %r); import golden_cases as g; "
            "print(g.render_case('block_temperature', %r, %r))"
            % (g.HERE, meshes, str(tmp_path / "b")))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    other = r.stdout.strip().splitlines()[-1]
    turned = g.render_case("block_temperature", meshes, str(tmp_path / "c"), camera_turn=1.0)
    same, moved = pv.compare_images(here, other), pv.compare_images(here, turned)
    print(f"\nsecond process {same:.2f}, camera turned 1 degree {moved:.2f}")
    assert same <= THRESHOLD < moved


@pytest.mark.parametrize("name", list(g.CASES))
def test_images_are_not_blank(name, meshes, tmp_path):
    """The block covers a sensible share of the picture (measured 27-30% at 320 x 240:
    the camera fits the bounding sphere), and the size is the one asked for."""
    img = _image(g.render_case(name, meshes, str(tmp_path / name)))
    assert img.shape == (g.RES[1], g.RES[0], 3)
    share = _object_mask(img).mean()
    print(f"\n{name}: object covers {share:.1%} of the image")
    assert 0.15 < share < 0.8


def test_temperature_colouring_follows_the_hot_and_cold_halves(meshes, tmp_path):
    """The block is 350 K at low x and 250 K at high x; the camera looks from -y, so the
    hot half is on the left of the image: red there, blue on the right (coolwarm)."""
    img = _image(g.render_case("block_temperature", meshes, str(tmp_path / "t")))
    mask = _object_mask(img)
    mask[:, int(0.8 * img.shape[1]):] = False  # the colour bar
    cols = np.flatnonzero(mask.any(axis=0))
    mid = (cols.min() + cols.max()) // 2
    left, right = mask.copy(), mask.copy()
    left[:, mid:] = False
    right[:, :mid] = False
    lr = img[left].mean(axis=0)
    rr = img[right].mean(axis=0)
    print(f"\nmean RGB left {np.round(lr)}, right {np.round(rr)}")
    assert lr[0] > lr[2] + 40, "hot half should be red"
    assert rr[2] > rr[0] + 40, "cold half should be blue"


def test_phase_and_object_colours_differ_between_halves(meshes, tmp_path):
    """Phase splits the block top/bottom, object left/right: the two images differ, and the
    phase image's top and bottom rows of the object differ in colour."""
    ph = _image(g.render_case("block_phase", meshes, str(tmp_path / "p")))
    ob = _image(g.render_case("block_object", meshes, str(tmp_path / "o")))
    assert np.abs(ph - ob).mean() > 5
    mask = _object_mask(ph)
    rows = np.flatnonzero(mask.any(axis=1))
    top = ph[rows.min() + 2][mask[rows.min() + 2]].mean(axis=0)
    bottom = ph[rows.max() - 2][mask[rows.max() - 2]].mean(axis=0)
    assert np.abs(top - bottom).sum() > 60, (top, bottom)


def test_movie_has_every_frame_at_the_image_size(tmp_path):
    import imageio.v3 as iio

    from sphpipe.io.meshes import write_mesh
    from sphpipe.render.images import render_meshes

    block = g.hot_cold_block()
    d = tmp_path / "m"
    d.mkdir()
    for k in range(7):
        block.vertices[:, 2] += 0.002
        write_mesh(str(d / f"frame_{k:06d}.ply"), block, "ply")
    r = render_meshes(str(d), str(tmp_path / "png"), movie=True, resolution=(320, 240),
                      color_by="temperature", temperature_range=(250.0, 350.0))
    assert r["written"] == 7 and len(r["pngs"]) == 7
    frames = list(iio.imiter(r["movie"]))
    assert len(frames) == 7
    assert frames[0].shape[:2] == (240, 320)
    # a second call finds everything up to date and leaves the movie alone
    stamp = os.stat(r["movie"]).st_mtime_ns
    again = render_meshes(str(d), str(tmp_path / "png"), movie=True, resolution=(320, 240),
                          color_by="temperature", temperature_range=(250.0, 350.0))
    assert again["written"] == 0 and again["skipped"] == 7
    assert os.stat(r["movie"]).st_mtime_ns == stamp


def test_particles_mode_draws_from_the_frame_file(tmp_path):
    from sphpipe.render.images import render_particles

    h5 = _tiny_frames(tmp_path)
    import h5py

    with h5py.File(h5, "r") as f:
        n = len(f["frames"])
    r = render_particles(str(h5), str(tmp_path / "png"), resolution=(320, 240))
    assert r["written"] == n >= 2
    for p in r["pngs"]:
        assert 0.02 < _object_mask(_image(p)).mean() < 0.8


def _tiny_frames(tmp_path):
    from tiny_scene import TINY

    (tmp_path / "tiny.toml").write_text(TINY, encoding="utf-8")
    out = tmp_path / "tiny.h5"
    r = subprocess.run([sys.executable, "-m", "sphpipe.cli", "simulate", "tiny.toml", "-o",
                        str(out)], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return out


def test_a_window_that_cannot_be_created_is_one_clear_error(monkeypatch):
    """The probe runs in a child process, so a VTK window that fails (a segfault there)
    becomes RenderUnavailable here, naming the window and what to install."""
    from sphpipe.render.offscreen import RenderUnavailable, configure

    monkeypatch.setenv("VTK_DEFAULT_OPENGL_WINDOW", "vtkNoSuchRenderWindow")
    with pytest.raises(RenderUnavailable) as e:
        configure()
    msg = str(e.value)
    assert "\n" not in msg and "\x1b" not in msg
    assert "vtkNoSuchRenderWindow" in msg and "libegl1" in msg


def test_liquid_and_solid_parts_of_a_frame_make_one_image(tmp_path):
    """`reconstruct --by phase` writes frame_N_liquid and frame_N_solid: both are drawn
    into frame_N.png (phase colours: blue liquid below, orange solid above)."""
    from sphpipe.io.meshes import write_mesh
    from sphpipe.render.images import mesh_sequence, render_meshes
    from sphpipe.surface.mesh import SurfaceMesh

    block = g.hot_cold_block()
    d = tmp_path / "m"
    d.mkdir()
    low = block.vertices[:, 2] < block.vertices[:, 2].mean()
    for tag, ph, dz in (("liquid", 0, 0.0), ("solid", 1, 0.12)):
        m = SurfaceMesh(block.vertices + [0, 0, dz], block.faces,
                        dict(block.point_data, phase=np.full(len(low), ph, dtype=np.int8)))
        write_mesh(str(d / f"frame_000000_{tag}.ply"), m, "ply")
    assert len(mesh_sequence(str(d))[0]) == 2
    r = render_meshes(str(d), str(tmp_path / "png"), color_by="phase", resolution=(320, 240))
    img = _image(r["pngs"][0])
    mask = _object_mask(img)
    rows = np.flatnonzero(mask.any(axis=1))
    top = img[rows.min() + 3][mask[rows.min() + 3]].mean(axis=0)
    bottom = img[rows.max() - 3][mask[rows.max() - 3]].mean(axis=0)
    assert top[0] > top[2] + 40 and bottom[2] > bottom[0] + 40, (top, bottom)


@pytest.mark.parametrize("args, words", [
    (["render", "no_such_folder", "-o", "png"], ["no_such_folder", "no such folder"]),
    (["render", "{meshes}", "-o", "png", "--resolution", "641x480"], ["--resolution", "even"]),
    (["render", "{meshes}", "-o", "png", "--resolution", "big"], ["--resolution", "WIDTHxHEIGHT"]),
    (["render", "{meshes}", "-o", "png", "--colormap", "nonsense"], ["nonsense", "colormap"]),
    (["render", "{meshes}", "-o", "png", "--particles"], ["{meshes}"]),
])
def test_bad_render_input_is_one_line_exit_2(args, words, meshes, tmp_path):
    args = [a.format(meshes=meshes) for a in args]
    r = subprocess.run([sys.executable, "-m", "sphpipe.cli", *args], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in r.stderr
    for w in words:
        assert w.format(meshes=meshes) in lines[0], lines[0]
    assert not (tmp_path / "png").exists() or not any(
        p.suffix == ".png" for p in (tmp_path / "png").iterdir())


def test_shadows_render_without_shader_errors(meshes, tmp_path, capfd):
    """VTK's shadow pass cannot shade line actors (measured: a shader error, drawn as a red
    box); the container edges are tubes with shadows on. No VTK error, and the image
    differs from the one without shadows."""
    import dataclasses

    from sphpipe.render import images
    from sphpipe.render.settings import RenderSettings

    container = ((0.0, 0.0, 0.0), (0.3, 0.2, 0.15), True)

    frames = images.mesh_sequence(meshes)
    pngs = []
    for shadows in (False, True):
        s = dataclasses.replace(RenderSettings(resolution=(320, 240), color_by="phase"),
                                container=container, shadows=shadows)
        r = images.render_sequence(frames, lambda ps: [images.read_mesh(p) + ("mesh",)
                                                       for p in ps],
                                   str(tmp_path / str(shadows)), s,
                                   signature=images._signature, extent=container[:2])
        pngs.append(r["pngs"][0])
    err = capfd.readouterr().err
    assert "ERR|" not in err, err[-500:]
    a, b = _image(pngs[0]), _image(pngs[1])
    red = (b[..., 0] > 200) & (b[..., 1] < 60) & (b[..., 2] < 60)
    assert red.mean() < 1e-3
    assert np.abs(a - b).mean() > 2
