"""`sphpipe reconstruct` of other tools' particle files (sphpipe/surface/sources.py) and of
frame files that hold only what reconstruct reads.

The particles come from test_reconstruct_cli.py's tiny run (a 0.1 m cube of water, 125
particles at 0.02 m spacing, frames 0, 1, 2), written by ``sphpipe export`` as VTK, VTU
and PLY, by hand as splashsurf's XYZ and by ``splashsurf convert`` as BGEO: reconstructed
with ``--spacing 0.02`` each gives the frame file's own surface.
"""

import json
import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest
from test_reconstruct_cli import SCENE

from sphpipe.io.meshes import read_mesh
from sphpipe.surface.mesh import SurfaceParams

SPACING = 0.02
N_FRAMES = 3
CARRIED = ("temperature", "phase", "object_id", "velocity")  # what a frame file's mesh has


def _cli(args, cwd):
    if args and args[0] == "reconstruct":
        args = [*args, "--no-progress"]
    return subprocess.run([sys.executable, "-m", "sphpipe.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300, env=dict(os.environ))


def _one_line_error(r, *words):
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout, r.stderr
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """(folder, frame file, its meshes' folder), the meshes reconstructed from the file."""
    from sphpipe.surface.run import reconstruct_file

    d = tmp_path_factory.mktemp("sources")
    (d / "tiny.toml").write_text(SCENE, encoding="utf-8")
    r = _cli(["simulate", "tiny.toml", "-o", "tiny.h5", "--no-progress"], d)
    assert r.returncode == 0, r.stderr
    reconstruct_file(d / "tiny.h5", d / "mesh_h5")
    return d, d / "tiny.h5", d / "mesh_h5"


def _meshes(folder):
    return sorted(n for n in os.listdir(folder) if n.startswith("frame_") and n.endswith(".vtu"))


def _sidecar(path):
    with open(f"{path}.json") as fh:
        return json.load(fh)


def _same_surface(mine, theirs, carried=CARRIED):
    """The meshes of folder ``theirs`` are those of ``mine`` (the frame file's): the same
    files, vertices to 1e-6 m, triangles, the carried attributes and parameters."""
    names = _meshes(mine)
    assert _meshes(theirs) == names == [f"frame_{k:06d}.vtu" for k in range(N_FRAMES)]
    for n in names:
        p, f, data = read_mesh(str(mine / n))
        q, g, other = read_mesh(str(theirs / n))
        assert len(p) > 100
        assert q.shape == p.shape and np.allclose(q, p, rtol=0, atol=1e-6)
        assert np.array_equal(f, g)
        for a in carried:
            assert np.allclose(other[a], data[a], rtol=0, atol=1e-5), a
        assert _sidecar(theirs / n)["params"] == _sidecar(mine / n)["params"] == \
            SurfaceParams.from_spacing(SPACING).as_dict()
    return names


@pytest.mark.parametrize("fmt,given", [("vtk", "pattern"), ("vtu", "folder"), ("ply", "folder")])
def test_exported_particles_reconstruct_to_the_frame_files_surface(run, fmt, given):
    from sphpipe.io.export import export_particles

    d, h5, mine = run
    out = d / f"export_{fmt}"
    # a folder's numbered files are the sequence: the walls' boundary.EXT is left out
    export_particles(h5, out, fmt, boundary=given == "folder")
    source = out / f"particles_*.{fmt}" if given == "pattern" else out
    theirs = d / f"mesh_{fmt}"
    r = _cli(["reconstruct", source, "-o", theirs, "--spacing", SPACING], d)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert r.stdout.startswith(f"wrote {N_FRAMES} meshes"), r.stdout
    for k, n in enumerate(_same_surface(mine, theirs)):
        _, _, data = read_mesh(str(theirs / n))
        # the export's other arrays are carried too: density, pressure, mass, the row id
        assert {"density", "pressure", "mass", "id", "strain", "body_id"} <= set(data)
        assert data["velocity"].shape == (len(data["id"]), 3)  # PLY's vx, vy, vz joined
        side = _sidecar(theirs / n)
        assert "source" not in side  # render finds no frame file: its defaults
        assert os.path.samefile(theirs / side["particle_file"],
                                out / f"particles_{k:06d}.{fmt}")
        assert side["frame"] == k
    # a second run finds every mesh up to date
    again = _cli(["reconstruct", source, "-o", theirs, "--spacing", SPACING], d)
    assert again.stdout.startswith(f"wrote 0 meshes, skipped {N_FRAMES}"), again.stdout


def _positions(h5):
    with h5py.File(h5, "r") as f:
        return [f["frames"][f"{k:06d}"]["position"][()] for k in range(N_FRAMES)]


def test_hand_written_xyz_sorted_by_number_is_the_same_surface(run):
    """Raw little-endian float32 triples; the names p_1, p_2, p_10 are sorted by number
    (as text p_10 would come before p_2)."""
    d, h5, mine = run
    folder = d / "xyz"
    folder.mkdir()
    for k, (number, x) in enumerate(zip((1, 2, 10), _positions(h5))):
        x.astype("<f4").tofile(folder / f"p_{number}.xyz")
    theirs = d / "mesh_xyz"
    r = _cli(["reconstruct", folder / "p_*.xyz", "-o", theirs, "--spacing", SPACING], d)
    assert r.returncode == 0, r.stderr
    # positions only: every particle liquid (as the tiny run's are), phase 0 on the mesh
    _same_surface(mine, theirs, carried=("phase",))
    with open(theirs / "surface.vtu.series") as fh:  # the files have no time: their place
        assert [e["time"] for e in json.load(fh)["files"]] == [0.0, 1.0, 2.0]
    for k, n in enumerate(_meshes(theirs)):
        _, _, data = read_mesh(str(theirs / n))
        assert sorted(data) == ["normals", "phase"] and not data["phase"].any()
        assert _sidecar(theirs / n)["particle_file"].endswith(f"p_{(1, 2, 10)[k]}.xyz")


def test_bgeo_written_by_splashsurf_convert_is_read(run, tmp_path):
    """pysplashsurf only reads BGEO; its `splashsurf convert` writes one (gzip-compressed
    BgeoV 5) with the positions only, which is what this test reads. One process per
    file: splashsurf sets up its logger once per process."""
    from sphpipe.io.export import export_particles
    from sphpipe.surface.sources import read_particles

    d, h5, mine = run
    export_particles(h5, tmp_path / "vtk", "vtk")
    folder = tmp_path / "bgeo"
    folder.mkdir()
    for k in range(N_FRAMES):
        args = ["splashsurf", "convert", "-q", "--particles",
                str(tmp_path / "vtk" / f"particles_{k:06d}.vtk"),
                "-o", str(folder / f"particles_{k:06d}.bgeo")]
        r = subprocess.run([sys.executable, "-c", "import sys, pysplashsurf; "
                            "pysplashsurf.run_splashsurf(sys.argv[1:])", *args],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert (folder / f"particles_{k:06d}.bgeo").read_bytes()[:2] == b"\x1f\x8b"  # gzip
    for k, x in enumerate(_positions(h5)):
        points, arrays = read_particles(folder / f"particles_{k:06d}.bgeo")
        assert points.dtype.isnative and np.array_equal(points, x)
        assert arrays == {}
    theirs = tmp_path / "mesh"
    r = _cli(["reconstruct", folder, "-o", theirs, "--spacing", SPACING], tmp_path)
    assert r.returncode == 0, r.stderr
    _same_surface(mine, theirs, carried=("phase",))


def test_render_draws_foreign_meshes_without_a_frame_file(run):
    d, _, _ = run
    meshes = d / "mesh_vtk"
    if not meshes.exists():  # the VTK case of the parametrised test did not run first
        from sphpipe.io.export import export_particles

        export_particles(d / "tiny.h5", d / "export_vtk", "vtk")
        assert _cli(["reconstruct", d / "export_vtk", "-o", meshes, "--spacing", SPACING],
                    d).returncode == 0
    r = _cli(["render", meshes, "-o", d / "png", "--resolution", "64x48", "--no-progress"], d)
    assert r.returncode == 0, r.stderr
    assert sorted(n for n in os.listdir(d / "png") if n.endswith(".png")) == [
        f"frame_{k:06d}.png" for k in range(N_FRAMES)]


def test_bad_particle_input_is_one_line_exit_2_and_writes_nothing(run, tmp_path):
    d, h5, _ = run
    out = tmp_path / "mesh"
    _one_line_error(_cli(["reconstruct", tmp_path / "none_*.vtk", "-o", out, "--spacing",
                          SPACING], tmp_path), "none_*.vtk", "matches no file")
    (tmp_path / "empty.xyz").write_bytes(b"")
    _one_line_error(_cli(["reconstruct", tmp_path / "empty.xyz", "-o", out, "--spacing",
                          SPACING], tmp_path), "empty.xyz", "no points")
    (tmp_path / "odd.xyz").write_bytes(b"\0" * 13)
    _one_line_error(_cli(["reconstruct", tmp_path / "odd.xyz", "-o", out, "--spacing",
                          SPACING], tmp_path), "odd.xyz", "13 bytes", "triples")
    (tmp_path / "junk.vtk").write_text("not a vtk file\n")
    _one_line_error(_cli(["reconstruct", tmp_path / "junk.vtk", "-o", out, "--spacing",
                          SPACING], tmp_path), "junk.vtk", "not a readable VTK")
    np.zeros((4, 3), "<f4").tofile(tmp_path / "four.xyz")
    _one_line_error(_cli(["reconstruct", tmp_path / "four.xyz", "-o", out], tmp_path),
                    "four.xyz", "--spacing")
    _one_line_error(_cli(["reconstruct", h5, "-o", out, "--spacing", SPACING], tmp_path),
                    "tiny.h5", "--spacing")
    _one_line_error(_cli(["reconstruct", tmp_path / "four.xyz", "-o", out, "--spacing",
                          SPACING, "--materials", "water"], tmp_path), "--materials")
    assert not out.exists(), "nothing written for bad input"


def test_a_frame_file_without_what_reconstruct_does_not_read_still_reconstructs(run, tmp_path):
    """No /boundary, and frames without strain, pressure, density and body_id: the same
    meshes as the whole file's. Other readers still refuse it (open_frames' and
    check_frame's defaults are unchanged)."""
    from sphpipe.io.frames import FormatError, check_frame, open_frames

    d, h5, mine = run
    bare = tmp_path / "bare.h5"
    shutil.copyfile(h5, bare)
    with h5py.File(bare, "r+") as f:
        del f["boundary"]
        for name in f["frames"]:
            for field in ("strain", "pressure", "density", "body_id"):
                del f["frames"][name][field]
    theirs = tmp_path / "mesh"
    r = _cli(["reconstruct", bare, "-o", theirs], tmp_path)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert r.stdout.startswith(f"wrote {N_FRAMES} meshes"), r.stdout
    _same_surface(mine, theirs)
    with pytest.raises(FormatError, match="damaged frame file: no boundary/position"):
        open_frames(bare)
    with open_frames(bare, needs=("frames",)) as f:
        with pytest.raises(FormatError, match="frame 0: no dataset density"):
            check_frame(f, 0)
        check_frame(f, 0, needs=("position", "phase"))
        with pytest.raises(FormatError, match="frame 0: no dataset strain"):
            check_frame(f, 0, needs=("position", "strain"))


def test_y_up_particles_are_turned_to_z_up(run):
    """The export's particles turned to y up ((x, y, z) -> (x, z, -y), as SPlisHSPlasH and
    Houdini write them), velocity too, reconstructed with --up y: the frame file's own
    surface (vertices to 1e-6 m, velocity carried as the frame file's)."""
    import meshio

    from sphpipe.io.export import export_particles

    d, h5, mine = run
    out = d / "export_y_up"
    export_particles(h5, out, "vtk")
    for name in os.listdir(out):
        m = meshio.read(out / name)

        def y_up(a):
            return np.stack([a[:, 0], a[:, 2], -a[:, 1]], axis=1)

        data = {k: (y_up(v) if v.ndim == 2 and v.shape[1] == 3 else v)
                for k, v in m.point_data.items()}
        meshio.write(out / name, meshio.Mesh(y_up(m.points), m.cells, point_data=data),
                     file_format="vtk42", binary=True)
    theirs = d / "mesh_y_up"
    r = _cli(["reconstruct", out / "particles_*.vtk", "-o", theirs, "--spacing", SPACING,
              "--up", "y"], d)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    _same_surface(mine, theirs)


def test_a_splishsplash_run_is_reconstructed_and_rendered(tmp_path):
    """SPlisHSPlasH's own VTK particle output (pysplishsplash 2.19, a bench dependency:
    skipped where it is not installed) of a small dam break, y up: `sphpipe reconstruct
    'ParticleData_Fluid_*.vtk' --spacing 0.05 --up y` gives a mesh per file, z up (the
    first surface wraps the first file's particles turned to z up, less than a spacing
    out on every side; the velocity carried as a vector), and `sphpipe render` draws
    each."""
    import glob
    import importlib.util

    if importlib.util.find_spec("pysplishsplash") is None:  # not imported here: see below
        pytest.skip("pysplishsplash (a bench dependency) is not installed")

    import meshio

    import splishsplash_particles as spl

    # in a child with the system libGLdispatch preloaded: importing pysplishsplash
    # without it segfaults (benchmarks/splishsplash_dambreak.py)
    env = dict(os.environ, OMP_NUM_THREADS="2")
    lib = "/usr/lib/x86_64-linux-gnu/libGLdispatch.so.0"
    if os.path.exists(lib):
        env["LD_PRELOAD"] = lib
    r = subprocess.run([sys.executable, spl.__file__, str(tmp_path / "spl")], env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-500:]
    files = glob.glob(str(tmp_path / "spl" / "out" / "vtk" / "ParticleData_Fluid_*.vtk"))
    assert len(files) == 7
    out = tmp_path / "meshes"
    r = _cli(["reconstruct", str(tmp_path / "spl" / "out" / "vtk" / "ParticleData_Fluid_*.vtk"),
              "-o", out, "--spacing", str(2 * spl.RADIUS), "--up", "y"], tmp_path)
    assert r.returncode == 0, r.stderr
    first = meshio.read(out / "frame_000000.vtu")
    lo, hi = first.points.min(axis=0), first.points.max(axis=0)
    # the first file's particles, y up there: in z-up terms (x, -z, y)
    p = meshio.read(sorted(files, key=lambda f: int(f.rsplit("_", 1)[1][:-4]))[0]).points
    p = np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)
    # the surface wraps the particles, less than a spacing out (0.6 spacings at a face)
    assert np.all(lo < p.min(axis=0)) and np.all(hi > p.max(axis=0))
    assert np.all(p.min(axis=0) - lo < 2 * spl.RADIUS)
    assert np.all(hi - p.max(axis=0) < 2 * spl.RADIUS)
    assert first.point_data["velocity"].shape == (len(first.points), 3)
    r = _cli(["render", out, "-o", tmp_path / "png", "--resolution", "160x120",
              "--no-progress"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(tmp_path / "png")).count("frame_000006.png") == 1
    assert len(glob.glob(str(tmp_path / "png" / "frame_*.png"))) == 7
