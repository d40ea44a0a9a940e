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
