"""`sphpipe reconstruct` through the real command line, on a tiny frame file.

The frame file comes from ``sphpipe simulate`` on a 0.1 m cube of water (125 particles,
spacing 0.02 m) in a 0.2 m open tank, 0.05 s at 40 fps: frames 0, 1, 2 at t = 0, 0.025,
0.05 s. Every command runs as ``python -m sphpipe.cli ...`` in a child process (stderr is
a pipe, so no progress bar); each takes about a second once Numba's cache is warm. The
error cases call the same console entry point (``sphpipe.cli:run``) in this process,
which saves an interpreter start each.
"""

import json
import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest
from cli_helpers import cli_here

from sphpipe.surface.mesh import SurfaceParams

SCENE = """\
name = "tiny"

[simulation]
duration = 0.05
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
name = "cube"
shape = "box"
material = "water"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.1]
"""
N_FRAMES = 3
TIMES = [0.0, 0.025, 0.05]


def _cli(args, cwd):
    if args and args[0] == "reconstruct":  # no progress lines: stderr holds errors only
        args = [*args, "--no-progress"]
    return subprocess.run([sys.executable, "-m", "sphpipe.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300, env=dict(os.environ))


def _ok(r):
    """Exit 0, nothing on stderr, one summary line; (written, skipped)."""
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    lines = r.stdout.splitlines()
    assert len(lines) == 1, lines
    words = lines[0].split()
    assert words[0] == "wrote" and words[2] == "meshes," and words[3] == "skipped", lines[0]
    assert "up to date" in lines[0]
    return int(words[1]), int(words[4])


def _run(frames, out, cwd, *extra):
    """(written, skipped) of a successful ``sphpipe reconstruct FRAMES -o OUT EXTRA...``."""
    return _ok(_cli(["reconstruct", frames, "-o", out, *extra], cwd))


def _one_line_error(r):
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout, r.stderr
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    assert r.stdout == ""
    return lines[0]


def _meshes(folder, ext=".vtu"):
    return sorted(p for p in os.listdir(folder) if p.startswith("frame_") and p.endswith(ext))


def _series(folder, fmt="vtu"):
    with open(os.path.join(folder, f"surface.{fmt}.series")) as fh:
        doc = json.load(fh)
    assert doc["file-series-version"] == "1.0"
    return [(e["name"], e["time"]) for e in doc["files"]]


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    d = tmp_path_factory.mktemp("reconstruct_cli")
    (d / "tiny.toml").write_text(SCENE, encoding="utf-8")
    out = d / "tiny.h5"
    r = _cli(["simulate", "tiny.toml", "-o", out], d)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        assert sorted(f["frames"]) == [f"{k:06d}" for k in range(N_FRAMES)]
        times = [float(f["frames"][f"{k:06d}"].attrs["time"]) for k in range(N_FRAMES)]
    assert np.allclose(times, TIMES)
    return out


def _content(path):
    """Points, triangles and point data of a mesh file (meshio writes its version and,
    in a PLY, the time into the file, so bytes may differ between two writes of the same
    mesh)."""
    import meshio

    m = meshio.read(path)
    return m.points, m.cells_dict["triangle"], m.point_data


def _same_content(a, b):
    return (np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
            and a[2].keys() == b[2].keys() and all(np.array_equal(a[2][k], b[2][k]) for k in a[2]))


def _check_mesh_and_sidecar(folder, name, frames_path, frame, params=None):
    import meshio

    path = os.path.join(folder, name)
    m = meshio.read(path)
    assert len(m.points) > 100 and len(m.cells_dict["triangle"]) > 100
    assert {"temperature", "phase", "object_id"} <= set(m.point_data)
    with open(path + ".json") as fh:
        side = json.load(fh)
    want = params or SurfaceParams.from_spacing(0.02).as_dict()
    assert side["params"] == pytest.approx(want)
    # relative to the mesh folder (issue 16: an absolute path pointed elsewhere once the
    # output folder moved)
    assert not os.path.isabs(side["source"])
    assert os.path.samefile(os.path.join(folder, side["source"]), frames_path)
    assert side["vertices"] == len(m.points)
    assert side["frame"] == frame
    assert side["time"] == pytest.approx(TIMES[frame])
    return side


def test_one_mesh_per_frame_and_a_series(frames, tmp_path):
    # the library's default format (the command line's --format passes its own): one
    # VTU per frame and its series, nothing else
    from sphpipe.render.images import mesh_sequence, read_mesh
    from sphpipe.surface.run import reconstruct_file

    out = tmp_path / "mesh"
    r = reconstruct_file(frames, out)
    assert (r["written"], r["skipped"]) == (N_FRAMES, 0)
    names = _meshes(out)
    assert names == [f"frame_{k:06d}.vtu" for k in range(N_FRAMES)] == r["files"]
    assert sorted(os.listdir(out)) == sorted(
        names + [n + ".json" for n in names] + ["surface.vtu.series"]), "no stray files"
    series = _series(out)
    assert sorted(n for n, _ in series) == names, "the series lists every mesh file"
    assert all((out / n).is_file() for n, _ in series)
    # the renderer takes a folder of VTUs alone, with every vertex array
    assert mesh_sequence(str(out)) == {k: [str(out / n)] for k, n in enumerate(names)}
    points, faces, data = read_mesh(str(out / names[0]))
    assert sorted(data) == ["normals", "object_id", "phase", "temperature", "velocity"]
    assert data["normals"].shape == data["velocity"].shape == points.shape
    times = [t for _, t in series]
    assert all(a < b for a, b in zip(times, times[1:])), times
    assert times == pytest.approx(TIMES)
    for k, name in enumerate(names):
        _check_mesh_and_sidecar(out, name, frames, k)


def test_frames_slice_selects_frames_0_and_2(frames, tmp_path):
    out = tmp_path / "mesh"
    assert _run(frames, out, tmp_path, "--frames", "0:3:2") == (2, 0)
    assert _meshes(out) == ["frame_000000.vtu", "frame_000002.vtu"]
    assert _series(out) == [("frame_000000.vtu", pytest.approx(0.0)),
                            ("frame_000002.vtu", pytest.approx(0.05))]
    _check_mesh_and_sidecar(out, "frame_000002.vtu", frames, 2)


def test_rerun_skips_force_and_new_parameters_rewrite(frames, tmp_path):
    out = tmp_path / "mesh"
    assert _run(frames, out, tmp_path) == (N_FRAMES, 0)
    paths = [out / n for n in _meshes(out)]
    first = {p: (p.read_bytes(), os.stat(p).st_mtime_ns) for p in paths}
    content = {p: _content(p) for p in paths}

    # an identical run touches nothing
    r = _cli(["reconstruct", frames, "-o", out], tmp_path)
    assert _ok(r) == (0, N_FRAMES)
    assert f"skipped {N_FRAMES} up to date" in r.stdout
    assert {p: (p.read_bytes(), os.stat(p).st_mtime_ns) for p in paths} == first

    # --force rewrites: mark the files, and the marks must be gone, the meshes as before
    for p in paths:
        p.write_bytes(b"marker")
    assert _run(frames, out, tmp_path, "--force") == (N_FRAMES, 0)
    for p in paths:
        assert p.read_bytes() != b"marker"
        assert _same_content(_content(p), content[p]), "same mesh again (deterministic)"

    # a new --radius rewrites and is recorded; the same radius again skips
    assert _run(frames, out, tmp_path, "--radius", "0.013") == (N_FRAMES, 0)
    # a --radius alone is one R for liquids and solids (no liquid_* of their own)
    want = dict(SurfaceParams.from_spacing(0.02).as_dict(), radius=0.013,
                liquid_influence_radius=None, liquid_radius=None)
    for k, p in enumerate(paths):
        _check_mesh_and_sidecar(out, p.name, frames, k, params=want)
        assert not _same_content(_content(p), content[p])
    assert _run(frames, out, tmp_path, "--radius", "0.013") == (0, N_FRAMES)
    # back to the default radius: rewritten again
    assert _run(frames, out, tmp_path) == (N_FRAMES, 0)
    # --no-correction is a parameter too
    assert _run(frames, out, tmp_path, "--no-correction") == (N_FRAMES, 0)


def test_a_changed_iso_rewrites_the_meshes_and_is_recorded(frames, tmp_path):
    from sphpipe.io.frames import FormatError
    from sphpipe.surface.run import reconstruct_file

    out = tmp_path / "mesh"
    assert reconstruct_file(frames, out)["written"] == N_FRAMES
    r = reconstruct_file(frames, out, iso=0.004)
    assert (r["written"], r["skipped"]) == (N_FRAMES, 0), "not skipped as up to date"
    assert r["params"]["iso"] == 0.004
    side = _check_mesh_and_sidecar(out, "frame_000001.vtu", frames, 1,
                                   params=dict(SurfaceParams.from_spacing(0.02).as_dict(),
                                               iso=0.004))
    assert side["params"]["iso"] == 0.004
    r = reconstruct_file(frames, out, iso=0.004)
    assert (r["written"], r["skipped"]) == (0, N_FRAMES)
    assert reconstruct_file(frames, out)["written"] == N_FRAMES  # back to 0: rewritten
    with pytest.raises(FormatError) as e:
        reconstruct_file(frames, tmp_path / "bad", iso=0.03)
    assert str(e.value) == (f"{frames}: surface parameters: iso must be between -0.012 and "
                            f"0.028 m (-R and i_r - R), got 0.03")
    assert not (tmp_path / "bad").exists()


def test_iso_on_the_command_line_reaches_the_sidecar_and_a_bad_one_is_one_line(frames,
                                                                            tmp_path):
    out = tmp_path / "mesh"
    assert _ok(_cli(["reconstruct", frames, "-o", out, "--iso", "0.004", "--frames", "1"],
                    tmp_path)) == (1, 0)
    with open(out / "frame_000001.vtu.json") as fh:
        assert json.load(fh)["params"]["iso"] == 0.004
    r = _cli(["reconstruct", frames, "-o", tmp_path / "bad", "--iso", "0.03"], tmp_path)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == (f"error: {frames}: surface parameters: iso must be between -0.012 "
                        f"and 0.028 m (-R and i_r - R), got 0.03\n")
    assert not (tmp_path / "bad").exists()


def test_ply_on_request_for_blender(frames, tmp_path):
    # --format ply alone: binary PLY with float32 vertices (Blender's importer and its
    # exporter's own "property float x"), the normals as nx ny nz; its own series
    import meshio

    out = tmp_path / "mesh"
    assert _ok(_cli(["reconstruct", frames, "-o", out, "--format", "ply", "--frames", "1"],
                    tmp_path)) == (1, 0)
    assert sorted(os.listdir(out)) == ["frame_000001.ply", "frame_000001.ply.json",
                                       "surface.ply.series"]
    assert _series(out, "ply") == [("frame_000001.ply", pytest.approx(0.025))]
    head = (out / "frame_000001.ply").read_bytes()[:1000]
    assert head.startswith(b"ply\nformat binary_little_endian 1.0\n")
    assert b"property float x\nproperty float y\nproperty float z\n" in head
    m = meshio.read(out / "frame_000001.ply")
    assert m.points.dtype == np.float32
    assert {"temperature", "phase", "object_id", "nx", "ny", "nz"} <= set(m.point_data)


BAD_SPECS = ["x", "1.5", "7", "-1", "0:3:0", "1:2:3:4", "5:10"]


@pytest.mark.parametrize("spec", BAD_SPECS)
def test_bad_frames_spec_is_one_line_exit_2(frames, tmp_path, spec, capsys, monkeypatch):
    out = tmp_path / "mesh"
    line = _one_line_error(cli_here(["reconstruct", frames, "-o", out, "--frames", spec],
                                     capsys, monkeypatch, tmp_path))
    assert "--frames" in line and spec in line, line
    assert not out.exists() or not os.listdir(out), "nothing written for a bad --frames"


@pytest.mark.parametrize("kind", ["text", "hdf5", "missing"])
def test_input_that_is_not_a_frame_file_is_one_line_exit_2(tmp_path, kind, capsys, monkeypatch):
    bad = tmp_path / "input.h5"
    if kind == "text":
        bad.write_text("not a frame file\n", encoding="utf-8")
    elif kind == "hdf5":
        with h5py.File(bad, "w") as f:
            f.attrs["format"] = "something-else"
    out = tmp_path / "mesh"
    line = _one_line_error(cli_here(["reconstruct", bad, "-o", out], capsys, monkeypatch,
                                     tmp_path))
    assert str(bad) in line, line
    assert not out.exists() or not os.listdir(out)


def test_series_times_increase_for_a_reversed_slice(frames, tmp_path):
    out = tmp_path / "mesh"
    assert _run(frames, out, tmp_path, "--frames", "::-1") == (N_FRAMES, 0)
    times = [t for _, t in _series(out)]
    assert all(a < b for a, b in zip(times, times[1:])), times


def test_meshes_of_a_resimulated_frame_file_are_rewritten(frames, tmp_path):
    d = tmp_path
    (d / "b.toml").write_text(SCENE.replace("max = [0.1, 0.1, 0.1]", "max = [0.06, 0.06, 0.06]"),
                              encoding="utf-8")
    h5 = d / "run.h5"
    shutil.copyfile(frames, h5)
    out = d / "mesh"
    assert _run(h5, out, d, "--frames", "0") == (1, 0)
    assert _cli(["simulate", "b.toml", "-o", h5], d).returncode == 0
    assert _run(h5, out, d, "--frames", "0") == (1, 0)


@pytest.fixture(scope="module")
def mixed_frames(frames, tmp_path_factory):
    """The tiny frame file with the particles of x < 0.05 m relabelled elastic (phase 1),
    and temperature 300 K on the liquid, 250 K on the solid."""
    d = tmp_path_factory.mktemp("mixed")
    h5 = d / "mixed.h5"
    shutil.copyfile(frames, h5)
    with h5py.File(h5, "r+") as f:
        for name in f["frames"]:
            g = f["frames"][name]
            solid = g["position"][:, 0] < 0.05
            g["phase"][...] = np.where(solid, 1, 0).astype(np.int8)
            g["temperature"][...] = np.where(solid, 250.0, 300.0).astype(np.float32)
    return h5


def test_by_phase_writes_a_liquid_and_a_solid_surface(mixed_frames, tmp_path):
    import meshio

    out = tmp_path / "mesh"
    assert _run(mixed_frames, out, tmp_path, "--by", "phase") == (2 * N_FRAMES, 0)
    for tag, phase, temp in (("liquid", 0, 300.0), ("solid", 1, 250.0)):
        with open(out / f"surface_{tag}.vtu.series") as fh:
            names = [e["name"] for e in json.load(fh)["files"]]
        assert names == [f"frame_{k:06d}_{tag}.vtu" for k in range(N_FRAMES)]
        for n in names:
            m = meshio.read(out / n)
            assert len(m.cells_dict["triangle"]) > 50
            # every vertex of a part's mesh comes from that part's particles only
            assert np.all(m.point_data["phase"] == phase)
            np.testing.assert_allclose(m.point_data["temperature"], temp, rtol=1e-6)
            side = json.load(open(out / f"{n}.json"))
            assert side["part"] == tag and side["by"] == "phase"
    # the two halves of the cube: the solid mesh lies on the low-x side
    liq = meshio.read(out / "frame_000000_liquid.vtu").points
    sol = meshio.read(out / "frame_000000_solid.vtu").points
    assert sol[:, 0].mean() < liq[:, 0].mean() - 0.03
    assert _run(mixed_frames, out, tmp_path, "--by", "phase") == (0, 2 * N_FRAMES)
    # one surface again is a different setting: rewritten
    assert _run(mixed_frames, out, tmp_path) == (N_FRAMES, 0)


def test_workers_give_the_same_meshes_as_one_process(frames, tmp_path):
    a, b = tmp_path / "one", tmp_path / "two"
    assert _run(frames, a, tmp_path) == (N_FRAMES, 0)
    assert _run(frames, b, tmp_path, "--workers", "2") == (N_FRAMES, 0)
    assert _meshes(a) == _meshes(b)
    for n in _meshes(a):
        assert _same_content(_content(a / n), _content(b / n)), n
    assert _series(a) == _series(b)


@pytest.mark.parametrize("args", [["--workers", "0"], ["--smooth", "-1"], ["--decimate", "1"],
                                  ["--by", "object"]])
def test_bad_post_options_are_one_line_exit_2(frames, tmp_path, args, capsys, monkeypatch):
    out = tmp_path / "mesh"
    line = _one_line_error(cli_here(["reconstruct", frames, "-o", out, *args], capsys,
                                     monkeypatch, tmp_path))
    assert args[0] in line, line
    assert not out.exists()


def test_materials_selects_the_particles_of_those_materials(frames, tmp_path, capsys,
                                                            monkeypatch):
    # the tiny file with the particles of x < 0.05 m given a second material, "wax":
    # --materials wax reconstructs only them (every vertex within R of their side), both
    # names give the whole cube again, and a name the file does not have is one line
    # naming the ones it has, with nothing written
    import meshio

    h5 = tmp_path / "two.h5"
    shutil.copyfile(frames, h5)
    with h5py.File(h5, "r+") as f:
        x0 = f["frames"]["000000"]["position"][:, 0]
        f["particles"]["material"][...] = np.where(x0 < 0.05, 1, 0).astype(np.int32)
        f.attrs["material_names"] = np.array(["water", "wax"], dtype=h5py.string_dtype())
        wax_x = f["frames"]["000000"]["position"][:, 0][x0 < 0.05]
    assert _run(h5, tmp_path / "wax", tmp_path, "--frames", "0", "--materials", "wax") == (1, 0)
    wax = meshio.read(tmp_path / "wax" / "frame_000000.vtu").points
    R = SurfaceParams.from_spacing(0.02).radius
    assert wax[:, 0].max() <= wax_x.max() + 2 * R + 1e-6
    assert _run(h5, tmp_path / "both", tmp_path, "--frames", "0", "--materials",
                "water,wax") == (1, 0)
    assert _run(h5, tmp_path / "all", tmp_path, "--frames", "0") == (1, 0)
    both = meshio.read(tmp_path / "both" / "frame_000000.vtu").points
    every = meshio.read(tmp_path / "all" / "frame_000000.vtu").points
    assert len(both) == len(every) and len(wax) < 0.7 * len(every)
    # another selection is another setting: the meshes are rewritten
    assert _run(h5, tmp_path / "wax", tmp_path, "--frames", "0", "--materials", "water") == (1, 0)
    out = tmp_path / "none"
    line = _one_line_error(cli_here(["reconstruct", h5, "-o", out, "--materials", "choc"],
                                    capsys, monkeypatch, tmp_path))
    assert "--materials choc" in line and "water, wax" in line
    assert not out.exists() or not any(out.iterdir())
