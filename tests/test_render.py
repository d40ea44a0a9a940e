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
    """Pixels of a coloured surface: saturated (max - min channel above 45), which the
    background gradient (25 at most), the grey floor, its shadows and the container lines
    are not."""
    return (img.max(axis=2) - img.min(axis=2)) > 45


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
    """The block covers a sensible share of the picture (the camera frames the action;
    measured 36-38% at 320 x 240, counting saturated pixels), and the size is the one
    asked for."""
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


def test_shadows_fall_on_the_floor_and_never_on_lit_faces(meshes):
    """Shadow acne is the shadow-map artefact of a surface shadowing itself: dark bands
    across lit faces (issue 17 saw them with VTK's shadow pass). Drawn once without the
    block, once with it and no shadows, once with shadows: the block's pixels (those the
    block changes, two pixels in from its outline) must not darken with shadows on (below
    0.2 % by more than 10 grey levels: measured 0), and the floor around it must (above
    1.5 %: measured 3.2 %, the soft shadow falls mostly behind the block from this
    camera)."""
    import dataclasses

    from sphpipe.render import images
    from sphpipe.render.canvas import Canvas

    parts = [images.read_mesh(p) + ("mesh",) for p in images.mesh_sequence(meshes)[0]]
    pts = parts[0][0]
    extent = (pts.min(axis=0), pts.max(axis=0))
    base = images.settings_for(None, color_by="phase", resolution=(320, 240))
    camera = images.fit_camera(extent, base.resolution)
    shots = {}
    for name, shadows, content in (("empty", True, []), ("plain", False, parts),
                                   ("shadow", True, parts)):
        c = Canvas(dataclasses.replace(base, shadows=shadows), camera, extent)
        try:
            c.draw(content)
            shots[name] = c.image()[..., :3].astype(int)
        finally:
            c.close()
    from scipy.ndimage import binary_dilation, binary_erosion

    block = np.abs(shots["plain"] - shots["empty"]).max(axis=2) > 10
    darker = (shots["plain"].mean(axis=2) - shots["shadow"].mean(axis=2)) > 10
    # two pixels in from the outline: anti-aliased edge pixels blend the floor behind
    inner, outer = binary_erosion(block, iterations=2), ~binary_dilation(block, iterations=2)
    on_block, on_floor = darker[inner].mean(), darker[outer].mean()
    print(f"\nblock covers {block.mean():.1%}; darkened by the shadows: {on_block:.2%} of the "
          f"block, {on_floor:.1%} of the rest")
    assert block.mean() > 0.15
    assert on_block < 0.002
    assert on_floor > 0.015


def test_cut_away_keeps_only_what_lies_behind_the_plane(meshes):
    """The clip plane is vertical, through the focal point, facing the camera; with
    ``clip`` every surface point drawn lies behind it, and particles in a slab one
    spacing thick behind it are drawn as well."""
    import dataclasses

    from sphpipe.render import images
    from sphpipe.render.canvas import Canvas, clip_plane

    parts = [images.read_mesh(p) + ("mesh",) for p in images.mesh_sequence(meshes)[0]]
    pts = parts[0][0]
    extent = (pts.min(axis=0), pts.max(axis=0))
    s = dataclasses.replace(images.settings_for(None, color_by="phase", resolution=(320, 240)),
                            clip=True, shadows=False)
    camera = images.fit_camera(extent, s.resolution)
    origin, normal = clip_plane(camera)
    assert normal[2] == 0 and np.count_nonzero(normal) == 1
    assert np.dot(np.subtract(camera[0], origin), normal) > 0, "faces the camera"
    cloud = pts[::3]
    slab = {"phase": np.zeros(len(cloud), np.int8), "size": 4.0, "slab": 0.02}
    c = Canvas(s, camera, extent)
    try:
        c.draw(parts + [(cloud, None, slab, "points")])
        c.image()  # the mappers take their input when drawn
        drawn = [c.p.actors[n].mapper.dataset for n in c.names]
    finally:
        c.close()
    assert len(drawn) >= 2
    for obj in drawn:
        depth = (np.asarray(obj.points) - origin) @ normal
        assert depth.max() <= 1e-9 and obj.n_points > 0
    assert ((np.asarray(drawn[-1].points) - origin) @ normal).min() >= -0.02 - 1e-12


def test_material_colours_come_from_the_scene():
    """color_by = "material": a vertex takes its object's material colour from the scene
    (``[materials.NAME] color``) and, where the material has none, its phase's colour."""
    from sphpipe.phases import Phase
    from sphpipe.render.canvas import PHASE_RGB, vertex_colors
    from sphpipe.render.settings import RenderSettings

    s = RenderSettings(color_by="material", materials=(((1.0, 0.0, 0.0), 1.0), (None, 0.5)),
                       object_material=(1, 0))
    data = {"object_id": np.array([0, 1, 1, 7]), "phase": np.array([1, 0, 2, 2])}
    rgb, kw = vertex_colors(data, 4, s)
    assert kw == {"rgb": True}
    want = [np.array(PHASE_RGB[Phase.ELASTIC]) * 255, [255, 0, 0], [255, 0, 0],
            np.array(PHASE_RGB[Phase.RIGID]) * 255]  # object 7: no material known
    np.testing.assert_array_equal(rgb, np.array(want).astype(np.uint8))


def test_scene_materials_reach_the_render_settings(tmp_path):
    """The scene's material colours and opacities, and which object uses which material,
    are read from the scene text a frame file stores (its root attributes, as
    io.frames writes them; the material order is the file's material_names)."""
    import h5py

    from sphpipe.render.settings import settings_for

    from tiny_scene import TINY

    text = TINY.replace("[materials.water]", '[materials.water]\ncolor = "#ff8000"\n'
                                             'opacity = 0.5', 1)
    assert text != TINY
    path = tmp_path / "tiny.h5"
    with h5py.File(path, "w") as f:
        f.attrs.update(scene=text, overrides="", particle_spacing=0.02,
                       container_min=[0.0, 0.0, 0.0], container_max=[0.3, 0.3, 0.3],
                       material_names=np.array(["water"], dtype=h5py.string_dtype()))
    s = settings_for(str(path))
    assert s.color_by == "material"  # auto, one temperature
    assert s.materials[s.object_material[0]] == ((1.0, 128 / 255, 0.0), 0.5)


def _write(path, vertices, faces, phase):
    from sphpipe.io.meshes import write_mesh
    from sphpipe.surface.mesh import SurfaceMesh

    write_mesh(str(path), SurfaceMesh(np.asarray(vertices, dtype=float), np.asarray(faces),
                                      {"phase": np.full(len(vertices), phase, np.int8)}), "ply")


def _pool_and_ball(ball_at=(0.1, 0.1, 0.1)):
    """A closed box of liquid 0.2 m wide and a solid ball 0.12 m wide at ``ball_at``."""
    import trimesh

    box = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    box.apply_translation((0.1, 0.1, 0.1))
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.06)
    ball.apply_translation(ball_at)
    return box, ball


def test_a_solid_inside_a_liquid_shows_through_it_unless_opaque(tmp_path):
    """`reconstruct --by phase` of a ball under water: by default the liquid is drawn
    translucent and the ball's colour (orange, phase colours) shows at the image's
    centre, where an opaque liquid (`--opaque`, as every liquid was before) shows only
    blue."""
    box, ball = _pool_and_ball()
    d = tmp_path / "m"
    d.mkdir()
    _write(d / "frame_000000_liquid.ply", box.vertices, box.faces, 0)
    _write(d / "frame_000000_solid.ply", ball.vertices, ball.faces, 1)
    from sphpipe.render.images import render_meshes

    centre = {}
    for see in (True, False):
        png = render_meshes(str(d), str(tmp_path / f"png{see}"), color_by="phase",
                            resolution=(160, 120), shadows=False, see_through=see)["pngs"][0]
        centre[see] = _image(png)[55:65, 75:85].reshape(-1, 3).mean(axis=0)
    print(f"\nimage centre RGB: see-through {np.round(centre[True])}, opaque "
          f"{np.round(centre[False])}")
    assert centre[False][2] > centre[False][0] + 40  # blue: the liquid hides the ball
    assert centre[True][0] > centre[False][0] + 40  # the ball's orange shows


def test_a_sequence_with_a_solid_under_the_liquid_keeps_it_translucent_in_every_frame(
        tmp_path):
    """Frame 0 has the ball under the water, frame 1 the same pool with the ball beside
    it (melted away, lifted out): the plan decides over the sequence (settings.submerged,
    from a sample of its frames), so frame 1's pool is as translucent as frame 0's and a
    movie's pool does not turn opaque in between: frame 1's pool lets the floor and sky
    through, its blue over red 70 (measured) against 128 with --opaque; asserted 40
    less. Decided per frame, as before, frame 1 was opaque."""
    from sphpipe.render.images import plan_meshes, render_meshes

    box, ball = _pool_and_ball()
    _, away = _pool_and_ball(ball_at=(0.6, 0.1, 0.1))
    d = tmp_path / "m"
    d.mkdir()
    for k, b in ((0, ball), (1, away)):
        _write(d / f"frame_{k:06d}_liquid.ply", box.vertices, box.faces, 0)
        _write(d / f"frame_{k:06d}_solid.ply", b.vertices, b.faces, 1)
    assert plan_meshes(str(d), str(tmp_path / "plan")).settings.submerged is True
    assert plan_meshes(str(d), str(tmp_path / "plan1"), frames="1").settings.submerged is False
    blue = {}
    for see in (True, False):
        pngs = render_meshes(str(d), str(tmp_path / f"png{see}"), color_by="phase",
                             resolution=(160, 120), shadows=False, see_through=see)["pngs"]
        c = _image(pngs[1])[40:60, 25:45].reshape(-1, 3).mean(axis=0)  # the pool, frame 1
        blue[see] = c[2] - c[0]
    print(f"\nframe 1's pool, blue - red: see-through {blue[True]:.0f}, opaque {blue[False]:.0f}")
    assert blue[True] < blue[False] - 40


def test_which_solids_count_as_under_a_liquid():
    """canvas.submerged: a ball inside the pool is, and one half in it; the same ball
    beside the pool is not, nor one lying on its surface."""
    from sphpipe.render.canvas import submerged

    def parts(at):
        box, ball = _pool_and_ball(at)
        return [(box.vertices, box.faces, {"phase": np.zeros(len(box.vertices))}, "mesh"),
                (ball.vertices, ball.faces, {"phase": np.ones(len(ball.vertices))}, "mesh")]

    assert submerged(parts((0.1, 0.1, 0.1)))
    assert submerged(parts((0.1, 0.1, 0.2)))
    assert not submerged(parts((0.4, 0.1, 0.1)))
    assert not submerged(parts((0.1, 0.1, 0.261)))


def test_solid_particles_inside_one_surface_of_both_are_drawn_under_the_liquid():
    """Where one surface holds liquid and solid (the default reconstruct), the solid
    has no surface of its own under the liquid: its particles farther than a spacing
    from every vertex (images.buried_solids) are drawn as spheres, and the liquid
    translucent over them, so the ball's colour shows at the centre."""
    from sphpipe.render.canvas import Canvas
    from sphpipe.render.images import buried_solids, fit_camera, settings_for

    box, _ = _pool_and_ball()
    s = 0.02
    idx = np.stack(np.meshgrid(*(np.arange(-2, 3),) * 3, indexing="ij"), -1).reshape(-1, 3)
    ball = 0.1 + idx[np.linalg.norm(idx, axis=1) <= 2.0] * s
    rim = np.array([[0.1, 0.1, 0.005], [0.1, 0.005, 0.1]])  # solid, at the surface
    pts = np.concatenate([ball, rim])
    # the box, and two vertices (no faces) 4 mm from the rim's particles
    verts = np.concatenate([np.asarray(box.vertices, float), rim - [0.0, 0.0, 0.004]])
    mesh = (verts, box.faces, {"phase": np.zeros(len(verts))}, "mesh")
    b = buried_solids(pts, np.ones(len(pts), np.int8), [mesh], s)
    assert b[:len(ball)].all() and not b[len(ball):].any()
    assert not buried_solids(pts, np.zeros(len(pts), np.int8), [mesh], s).any()  # liquid
    settings = settings_for(None, color_by="phase", resolution=(160, 120), shadows=False)
    camera = fit_camera(((0.0, 0.0, 0.0), (0.2, 0.2, 0.2)), settings.resolution)
    shots = {}
    for name, parts in (("pool", [mesh]), ("ball", [mesh, (
            ball, None, {"phase": np.ones(len(ball)), "size": 14.0, "buried": True},
            "points")])):
        c = Canvas(settings, camera, ((0.0, 0.0, 0.0), (0.2, 0.2, 0.2)))
        try:
            c.draw(parts)
            shots[name] = c.image()[55:65, 75:85, :3].reshape(-1, 3).astype(float).mean(axis=0)
            assert c.under == (name == "ball")
        finally:
            c.close()
    print(f"\ncentre RGB: pool alone {np.round(shots['pool'])}, with the buried ball "
          f"{np.round(shots['ball'])}")
    assert shots["pool"][2] > shots["pool"][0] + 40  # blue
    # the orange ball under the blue: red up, blue down
    assert shots["ball"][0] - shots["ball"][2] > shots["pool"][0] - shots["pool"][2] + 80


def test_drops_fixed_outside_the_tank_lie_on_a_floor_that_reaches_them(tmp_path):
    """A drop fixed on the ground (phase 3) half a metre beyond the tank: the camera's fit
    leaves it out (a few vertices apart from the action), but the floor, which reached
    only the fitted action before, reaches under it, so it is drawn lying on the floor
    (not hanging in the air beyond its edge)."""
    import dataclasses

    import trimesh

    from sphpipe.io.meshes import write_mesh
    from sphpipe.render.canvas import floor_of
    from sphpipe.render.images import plan_meshes

    block = g.hot_cold_block()
    drop = trimesh.Trimesh([[0.7, 0.06, 0.0], [0.71, 0.06, 0.0], [0.7, 0.07, 0.0],
                            [0.7, 0.06, 0.008]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    d = tmp_path / "m"
    d.mkdir()
    n = len(block.vertices)
    assert len(drop.vertices) < 0.01 * n
    pts = np.concatenate([block.vertices, drop.vertices])
    faces = np.concatenate([block.faces, drop.faces + n])
    phase = np.concatenate([block.point_data["phase"], np.full(len(drop.vertices), 3)])
    from sphpipe.surface.mesh import SurfaceMesh

    write_mesh(str(d / "frame_000000.ply"), SurfaceMesh(pts, faces, {"phase": phase}), "ply")
    plan = plan_meshes(str(d), str(tmp_path / "png"), resolution=(160, 120))
    tank = dataclasses.replace(plan.settings, container=((0.0, 0.0, -0.01), (0.2, 0.12, 0.2),
                                                         True))
    lo, hi = (np.asarray(b) for b in plan.key["fit"])
    assert hi[0] < 0.3, "the fit leaves the drop out"

    def covers(floor):
        (cx, cy, _), sx, sy = floor
        xy = np.asarray(drop.vertices)[:, :2]
        return bool(np.all(np.abs(xy - [cx, cy]) <= [0.5 * sx, 0.5 * sy]))

    assert covers(floor_of(tank, plan.key["extent"]))
    assert not covers(floor_of(tank, plan.key["fit"]))  # the floor of before


def test_a_liquid_material_with_its_own_opacity_keeps_it_over_a_solid():
    """See-through sets the opacity of a liquid whose material sets none (SEE_THROUGH);
    a material's own opacity, 1 included, is kept."""
    from sphpipe.render.canvas import SEE_THROUGH, Canvas
    from sphpipe.render.images import fit_camera
    from sphpipe.render.settings import RenderSettings

    box, ball = _pool_and_ball()
    parts = [(box.vertices, box.faces, {"phase": np.zeros(len(box.vertices)),
                                        "object_id": np.zeros(len(box.vertices))}, "mesh"),
             (ball.vertices, ball.faces, {"phase": np.ones(len(ball.vertices)),
                                          "object_id": np.ones(len(ball.vertices))}, "mesh")]
    extent = ((0.0, 0.0, 0.0), (0.2, 0.2, 0.2))
    for given, want in ((None, SEE_THROUGH), (1.0, 1.0), (0.6, 0.6)):
        s = RenderSettings(resolution=(64, 48), color_by="phase", shadows=False,
                           materials=((None, given), (None, None)), object_material=(0, 1))
        c = Canvas(s, fit_camera(extent, s.resolution), extent)
        try:
            c.draw(parts)
            opacities = [c.p.actors[n].prop.opacity for n in c.names]
        finally:
            c.close()
        assert opacities == pytest.approx([want, 1.0]), (given, opacities)


def test_the_format_written_last_is_drawn_when_a_folder_holds_two(tmp_path):
    """A folder holding an earlier run's VTUs (an hour old) and this run's PLYs (a
    reconstruct --format ply into it) draws the PLYs; two formats written by one
    reconstruct (within SAME_RUN seconds) draw the first of FORMATS (vtu)."""
    import time

    from sphpipe.render.inputs import SAME_RUN, mesh_sequence

    for k in range(3):
        for ext in ("vtu", "ply"):
            (tmp_path / f"frame_{k:06d}.{ext}").write_bytes(b"")
    old = time.time() - 3600.0
    for k in range(3):
        os.utime(tmp_path / f"frame_{k:06d}.vtu", (old, old))
    assert mesh_sequence(str(tmp_path)) == {k: [str(tmp_path / f"frame_{k:06d}.ply")]
                                            for k in range(3)}
    now = time.time()
    for k in range(3):
        os.utime(tmp_path / f"frame_{k:06d}.vtu", (now - SAME_RUN / 2, now - SAME_RUN / 2))
    assert mesh_sequence(str(tmp_path)) == {k: [str(tmp_path / f"frame_{k:06d}.vtu")]
                                            for k in range(3)}


def test_meshes_without_a_scene_are_coloured_over_their_own_temperatures(tmp_path):
    """A folder of VTU meshes that names no frame file (another tool's output), with a
    temperature of 0 on one box and 100 on the other: by default (auto) and with
    --color-by temperature the two boxes take the two ends of the colormap (the data's
    own range); before, auto painted both one colour and temperature mapped both to the
    bottom of a fixed 283-303 K range."""
    import meshio
    import trimesh

    from sphpipe.render.images import plan_meshes, render_meshes

    left = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    left.apply_translation((0.05, 0.05, 0.05))
    right = left.copy()
    right.apply_translation((0.15, 0.0, 0.0))
    both = trimesh.util.concatenate([left, right])
    temperature = np.where(both.vertices[:, 0] < 0.1, 0.0, 100.0).astype(np.float32)
    d = tmp_path / "m"
    d.mkdir()
    meshio.write(str(d / "frame_000000.vtu"),
                 meshio.Mesh(both.vertices, [("triangle", both.faces)],
                             point_data={"temperature": temperature}))
    plan = plan_meshes(str(d), str(tmp_path / "plan"))
    assert plan.settings.color_by == "temperature"
    assert plan.settings.temperature_range == (0.0, 100.0)
    for by in (None, "temperature"):
        png = render_meshes(str(d), str(tmp_path / f"png{by}"), color_by=by,
                            resolution=(160, 120), shadows=False)["pngs"][0]
        img = _image(png).astype(float)
        cold = np.sum(img[..., 2] > img[..., 0] + 60)  # coolwarm's blue end
        warm = np.sum(img[..., 0] > img[..., 2] + 60)  # its red end
        print(f"\ncolor_by {by}: cold pixels {cold}, warm pixels {warm}")
        assert cold > 300 and warm > 300


def _speckle(png):
    """Mean |L - median5(L)| of the image's luminance over the floor's pixels (grey, not
    the sky) whose 5 x 5 neighbourhood is floor too: a smooth shadow gives little, a
    speckled one (holes between splatted vertices) much more."""
    from scipy.ndimage import binary_erosion, median_filter

    img = _image(png).astype(float)
    lum = img.mean(axis=2)
    floor = (img.max(axis=2) - img.min(axis=2) < 10) & (lum < 225)
    core = binary_erosion(floor, np.ones((5, 5)))
    return float(np.abs(lum - median_filter(lum, 5))[core].mean())


def test_a_coarse_mesh_casts_a_smooth_shadow(tmp_path, monkeypatch):
    """A 162-vertex sphere 5 cm above the floor (a mesh far coarser than the floor's
    shadow cells): its triangles are sampled for the shadow (canvas.surface_samples), so
    the shadow has no holes. Speckle measure (_speckle) measured 0.015 at 640 x 480;
    with the vertices alone, as before, 0.130: asserted below 0.05, and above it with
    the vertices alone."""
    import meshio
    import trimesh

    from sphpipe.render import canvas
    from sphpipe.render.images import render_meshes

    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
    ball.apply_translation((0.0, 0.0, 0.15))
    d = tmp_path / "m"
    d.mkdir()
    meshio.write(str(d / "frame_000000.vtu"),
                 meshio.Mesh(ball.vertices, [("triangle", ball.faces)],
                             point_data={"phase": np.zeros(len(ball.vertices), np.int8)}))
    smooth = _speckle(render_meshes(str(d), str(tmp_path / "a"),
                                    resolution=(640, 480))["pngs"][0])
    monkeypatch.setattr(canvas, "surface_samples", lambda pts, faces, step: pts)
    dotted = _speckle(render_meshes(str(d), str(tmp_path / "b"),
                                    resolution=(640, 480))["pngs"][0])
    print(f"\nspeckle: triangles sampled {smooth:.3f}, vertices alone {dotted:.3f}")
    assert smooth < 0.05 < dotted
