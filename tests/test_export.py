"""`sphpipe export` (sphpipe/io/export.py, sphpipe/cli_export.py) on a tiny real run.

The scene: a water pool (200 particles), an elastic wax cube (27, a second material) and
a nozzle whose 15 particles wait at its outlet (phase 4) and leave five at a time, at
spacing 0.02 m, 0.06 s at 50 fps: four frames with 227, 232, 237 and 242 particles in
the scene, 3,108 wall particles; a fraction of a second once Numba's cache is warm.

Facts asserted: each format read back (meshio for VTK, VTU and PLY, numpy for CSV,
splashsurf itself for VTK, VTU and PLY) holds exactly the particles not waiting, their
positions bit for bit (float32), every per-particle dataset of the frame and of
/particles with the file's values, and ``id``, the particle's row; one file per chosen
frame named particles_NNNNNN.EXT and nothing else in the folder; the walls only with
--boundary; bad input is one line, exit 2 and no output folder.
"""

import json
import os
import shutil
import subprocess
import sys

import click
import h5py
import meshio
import numpy as np
import pytest
from click.testing import CliRunner

from sphpipe.cli_export import export as export_cmd, register
from sphpipe.io.export import FORMATS, ExportError, export_particles
from sphpipe.io.frames import FRAME_FIELDS, PHASE_WAITING, FormatError
from sphpipe.scene import load_scene
from sphpipe.sim.run import simulate

SCENE = """\
name = "export_test"

[simulation]
duration = 0.06
fps = 50
particle_spacing = 0.02

[container]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.2, 0.3]

[materials.water]
rest_density = 1000.0
gas_constant = 100.0

[materials.wax]
rest_density = 900.0
gas_constant = 100.0
phase = "elastic"
youngs_modulus = 1e5
melting_point = 320.0
diffusivity = 1e-4

[[objects]]
name = "pool"
shape = "box"
material = "water"
min = [0.0, 0.0, 0.0]
max = [0.2, 0.2, 0.04]

[[objects]]
name = "cube"
shape = "box"
material = "wax"
min = [0.06, 0.06, 0.08]
max = [0.12, 0.12, 0.14]
temperature = 300.0

[[emitters]]
name = "tap"
material = "water"
center = [0.15, 0.15, 0.25]
radius = 0.02
velocity = [0.0, 0.0, -1.0]
start = 0.0
stop = 0.04
temperature = 330.0
"""

N_PARTICLES = 200 + 27 + 15
IN_SCENE = [227, 232, 237, 242]  # per frame: the 15 emitter particles leave 5 at a time
N_WALLS = 3108
# every attribute of a frame's file: the frame's datasets but the positions, the
# constants of /particles (vertex_index is the .xdmf's, not data) and the row id
ATTRIBUTES = [f for f in FRAME_FIELDS if f != "position"] + ["mass", "material", "id"]
CSV_HEADER = ("x,y,z,vx,vy,vz,density,pressure,temperature,phase,object_id,body_id,strain,"
              "mass,material,id")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("export_run")
    scene = folder / "export_test.toml"
    scene.write_text(SCENE)
    out = folder / "run.h5"
    result = simulate(load_scene(scene), out)
    assert result.error is None and result.frames == 4
    return out


@pytest.fixture(scope="module")
def truth(run):
    """What the frame file holds: per frame, the mask of particles in the scene and
    every attribute an exported file must carry, over all particles."""
    frames = []
    with h5py.File(run, "r") as f:
        const = {k: f["particles"][k][()] for k in ("mass", "material")}
        walls = f["boundary/position"][()], f["boundary/phase"][()]
        for k in range(len(f["frames"])):
            g = f["frames"][f"{k:06d}"]
            data = {name: g[name][()] for name in FRAME_FIELDS}
            data.update(const, id=np.arange(N_PARTICLES, dtype=np.int32))
            frames.append((data["phase"] != PHASE_WAITING, data))
    return frames, walls


def test_the_run_has_waiting_particles_and_two_materials(truth):
    frames, (walls, wall_phase) = truth
    assert [int(keep.sum()) for keep, _ in frames] == IN_SCENE
    assert [int((~keep).sum()) for keep, _ in frames] == [15, 10, 5, 0]
    assert set(np.unique(frames[0][1]["material"])) == {0, 1}
    assert set(np.unique(frames[0][1]["body_id"])) == {-1, 0}
    assert walls.shape == (N_WALLS, 3) and np.all(wall_phase == 3)


def _read(path, fmt):
    """(points, {attribute: array}) of an exported file."""
    if fmt == "csv":
        with open(path) as fh:
            header = fh.readline().rstrip("\n").split(",")
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        cols = {name: table[:, j] for j, name in enumerate(header)}
        points = np.column_stack([cols.pop(a) for a in "xyz"])
        return points, _join_velocity(cols), header
    m = meshio.read(path)
    data = {k: np.asarray(v) for k, v in m.point_data.items()}
    return m.points, (_join_velocity(data) if fmt == "ply" else data), m


def _join_velocity(cols):
    out = dict(cols)
    out["velocity"] = np.column_stack([out.pop(f"v{a}") for a in "xyz"])
    return out


def _same(got, want, name):
    """Equal values; a float32 dataset read back as float64 (CSV) is compared as float32."""
    got = np.asarray(got).reshape(want.shape)
    if want.dtype.kind == "f" and want.dtype.itemsize == 4:
        got = got.astype(np.float32)
    np.testing.assert_array_equal(got, want, err_msg=name)


@pytest.mark.parametrize("fmt", FORMATS)
def test_each_frame_file_holds_every_dataset_of_the_particles_in_the_scene(run, truth, tmp_path, fmt):
    frames, _ = truth
    out = tmp_path / fmt
    r = export_particles(run, out, fmt)
    names = [f"particles_{k:06d}.{fmt}" for k in range(4)]
    assert sorted(os.listdir(out)) == names  # no walls, no temporary files
    assert r["files"] == [str(out / n) for n in names]
    assert r["written"] == 4 and r["frames"] == [0, 1, 2, 3] and r["points"] == IN_SCENE
    assert r["boundary"] is None and r["bad"] == []
    for k, (keep, data) in enumerate(frames):
        points, attrs, _ = _read(out / names[k], fmt)
        assert points.shape == (IN_SCENE[k], 3)
        if fmt != "csv":  # float32 (VTK legacy: big-endian)
            assert points.dtype.newbyteorder("=") == np.float32
        _same(points, data["position"][keep], "position")
        assert sorted(attrs) == sorted(ATTRIBUTES)
        for name in ATTRIBUTES:
            _same(attrs[name], data[name][keep], name)
            if fmt != "csv":  # the file's own types: float32, float64 mass, int8 phase, ...
                assert attrs[name].dtype.newbyteorder("=") == data[name].dtype, name
        assert not np.any(attrs["phase"] == PHASE_WAITING)


def test_the_formats_are_binary_vtk_42_and_csv_has_a_header(run, tmp_path):
    for fmt in FORMATS:
        export_particles(run, tmp_path / fmt, fmt, frames="1")
    with open(tmp_path / "vtk" / "particles_000001.vtk", "rb") as fh:
        head = fh.read(80).split(b"\n")
    assert head[0] == b"# vtk DataFile Version 4.2" and head[2] == b"BINARY"
    with open(tmp_path / "ply" / "particles_000001.ply", "rb") as fh:
        head = fh.read(200).split(b"\n")
    assert head[1] == b"format binary_little_endian 1.0"
    assert head[3:7] == [b"element vertex 232", b"property float x", b"property float y",
                         b"property float z"]
    assert b"element face" not in b"\n".join(head)
    assert meshio.read(tmp_path / "ply" / "particles_000001.ply").cells == []  # no faces
    text = (tmp_path / "vtu" / "particles_000001.vtu").read_text()
    assert '<DataArray type="Float32" Name="Points" NumberOfComponents="3" format="binary">' in text
    assert '<Piece NumberOfPoints="232" NumberOfCells="232">' in text
    assert 'compressor="vtkZLibDataCompressor"' in text
    lines = (tmp_path / "csv" / "particles_000001.csv").read_text().splitlines()
    assert lines[0] == CSV_HEADER and len(lines) == 1 + 232
    # vertex cells, one per particle (ParaView draws cells)
    m = meshio.read(tmp_path / "vtk" / "particles_000001.vtk")
    assert [(c.type, len(c.data)) for c in m.cells] == [("vertex", 232)]
    np.testing.assert_array_equal(m.cells[0].data[:, 0], np.arange(232))


def test_frames_selects_a_slice_of_frame_numbers(run, tmp_path):
    calls = []
    r = export_particles(run, tmp_path, "vtk", frames="1:4:2",
                         progress=lambda done, total: calls.append((done, total)))
    assert sorted(os.listdir(tmp_path)) == ["particles_000001.vtk", "particles_000003.vtk"]
    assert r["frames"] == [1, 3] and r["points"] == [232, 242] and r["written"] == 2
    assert calls == [(1, 2), (2, 2)]
    r = export_particles(run, tmp_path / "last", "csv", frames="-1:")
    assert os.listdir(tmp_path / "last") == ["particles_000003.csv"] and r["frames"] == [3]


@pytest.mark.parametrize("fmt", FORMATS)
def test_the_walls_are_written_once_with_boundary(run, truth, tmp_path, fmt):
    _, (walls, wall_phase) = truth
    r = export_particles(run, tmp_path, fmt, frames="0:2", boundary=True)
    assert sorted(os.listdir(tmp_path)) == sorted(
        [f"boundary.{fmt}", f"particles_000000.{fmt}", f"particles_000001.{fmt}"])
    assert r["boundary"] == str(tmp_path / f"boundary.{fmt}") == r["files"][-1]
    assert r["written"] == 3
    if fmt == "csv":
        assert (tmp_path / "boundary.csv").read_text().splitlines()[0] == "x,y,z,phase"
        table = np.loadtxt(tmp_path / "boundary.csv", delimiter=",", skiprows=1)
        points, attrs = table[:, :3], {"phase": table[:, 3]}
    else:
        m = meshio.read(tmp_path / f"boundary.{fmt}")
        points, attrs = m.points, m.point_data
    assert points.shape == (N_WALLS, 3)
    _same(points, walls, "position")
    assert sorted(attrs) == ["phase"]
    _same(attrs["phase"], wall_phase, "phase")


@pytest.mark.parametrize("fmt", ["vtu", "ply", "csv"])
def test_datasets_a_file_adds_are_exported_too(run, tmp_path, fmt):
    """What is there is written, not a fixed list: a frame's extra per-particle dataset,
    a vector one and an extra constant; a dataset of another length is not per-particle."""
    copy = tmp_path / "more.h5"
    shutil.copy(run, copy)
    charge = np.linspace(-1.0, 1.0, N_PARTICLES)
    force = np.arange(3 * N_PARTICLES, dtype=np.float32).reshape(-1, 3)
    with h5py.File(copy, "r+") as f:
        f["frames/000003/force"] = force
        f["frames/000003/not_per_particle"] = np.zeros(5)
        f["particles/charge"] = charge
    export_particles(copy, tmp_path / "out", fmt, frames="3")
    _, attrs, extra = _read(tmp_path / "out" / f"particles_000003.{fmt}", fmt)
    if fmt == "csv":
        assert extra == CSV_HEADER.split(",")[:13] + ["force_x", "force_y", "force_z",
                                                       "charge", "mass", "material", "id"]
    if fmt != "vtu":  # one column per axis
        attrs["force"] = np.column_stack([attrs.pop(f"force_{a}") for a in "xyz"])
    assert sorted(attrs) == sorted(ATTRIBUTES + ["force", "charge"])
    _same(attrs["force"], force, "force")  # frame 3: no particle waits
    _same(attrs["charge"], charge, "charge")


def test_a_frame_with_every_particle_waiting_is_an_empty_file(run, tmp_path):
    copy = tmp_path / "waiting.h5"
    shutil.copy(run, copy)
    with h5py.File(copy, "r+") as f:
        f["frames/000000/phase"][...] = PHASE_WAITING
    r = export_particles(copy, tmp_path / "vtk", "vtk", frames="0")
    assert r["points"] == [0]
    assert meshio.read(tmp_path / "vtk" / "particles_000000.vtk").points.shape == (0, 3)
    export_particles(copy, tmp_path / "csv", "csv", frames="0")
    assert (tmp_path / "csv" / "particles_000000.csv").read_text() == CSV_HEADER + "\n"


SPLASHSURF = [sys.executable, "-c", "import sys, pysplashsurf; pysplashsurf.run_splashsurf(sys.argv)"]


def _splashsurf(*args, cwd):
    # its own process: splashsurf sets up its logger once per process
    r = subprocess.run(SPLASHSURF + list(args) + ["-q"], capture_output=True, text=True, cwd=cwd)
    assert r.returncode == 0, r.stderr[-2000:]


@pytest.mark.parametrize("fmt", ["vtk", "vtu", "ply"])
def test_splashsurf_reads_the_particles(run, truth, tmp_path, fmt):
    """splashsurf (pysplashsurf 0.14) reads each exported file's positions exactly (it
    reads VTK 4.2, and not meshio's default 5.1)."""
    frames, _ = truth
    export_particles(run, tmp_path, fmt, frames="2")
    _splashsurf("convert", "--particles", f"particles_000002.{fmt}", "-o", "positions.json",
                cwd=tmp_path)
    with open(tmp_path / "positions.json") as fh:
        got = np.array(json.load(fh), dtype=np.float32)
    keep, data = frames[2]
    np.testing.assert_array_equal(got, data["position"][keep])


def test_splashsurf_does_not_read_meshios_default_vtk_51(run, tmp_path):
    """Why the export writes VTK 4.2: the same particles in meshio's default legacy
    format (5.1) are refused by splashsurf."""
    export_particles(run, tmp_path, "vtk", frames="0")
    m = meshio.read(tmp_path / "particles_000000.vtk")
    meshio.write(tmp_path / "v51.vtk", m, file_format="vtk", binary=True)
    assert (tmp_path / "v51.vtk").read_bytes().startswith(b"# vtk DataFile Version 5.1\n")
    r = subprocess.run(SPLASHSURF + ["convert", "-q", "--particles", "v51.vtk", "-o", "p.json"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode != 0 and "Parse error: Tag" in r.stderr
    assert not (tmp_path / "p.json").exists()


def test_splashsurf_convert_writes_bgeo_with_the_positions_only(run, truth, tmp_path):
    """Why there is no --format bgeo through pysplashsurf: its convert drops every
    attribute, and the package has a BGEO reader (used here) but no writer."""
    import pysplashsurf.bgeo

    assert not any(n.startswith("write") for n in dir(pysplashsurf.bgeo))
    export_particles(run, tmp_path, "vtk", frames="1")
    _splashsurf("convert", "--particles", "particles_000001.vtk", "-o", "p.bgeo", cwd=tmp_path)
    m = pysplashsurf.bgeo.readbgeo_to_meshio(str(tmp_path / "p.bgeo"))
    keep, data = truth[0][1]
    np.testing.assert_array_equal(m.points, data["position"][keep])
    assert m.point_data == {}  # velocity, density, ... all gone


def test_splashsurf_reconstructs_the_sequence_with_an_attribute(run, tmp_path):
    """The `particles_{}.vtk` pattern: one surface per frame, density interpolated."""
    export_particles(run, tmp_path / "particles", "vtk")
    _splashsurf("reconstruct", "particles/particles_{}.vtk", "--output-dir", "surfaces",
                "-r", "0.01", "-l", "2.0", "-c", "0.5", "-a", "density", cwd=tmp_path)
    assert sorted(os.listdir(tmp_path / "surfaces")) == [
        f"particles_surface_{k:06d}.vtk" for k in range(4)]
    for k in range(4):
        m = meshio.read(tmp_path / "surfaces" / f"particles_surface_{k:06d}.vtk")
        assert len(m.points) > 100 and list(m.point_data) == ["density"]


def _cli(args):
    r = CliRunner().invoke(export_cmd, [str(a) for a in args])
    return r


def test_the_command_writes_the_files_and_says_so(run, tmp_path):
    out = tmp_path / "out"
    r = _cli([run, "-o", out, "--format", "ply", "--frames", "0:2", "--boundary", "--no-progress"])
    assert r.exit_code == 0, r.output
    assert r.stdout == f"wrote 2 frames as particles_NNNNNN.ply and boundary.ply in {out}\n"
    assert r.stderr == ""
    assert sorted(os.listdir(out)) == ["boundary.ply", "particles_000000.ply",
                                       "particles_000001.ply"]
    r = _cli([run, "-o", tmp_path / "default", "--no-progress"])  # the default: vtk, all
    assert r.exit_code == 0, r.output
    assert sorted(os.listdir(tmp_path / "default")) == [f"particles_{k:06d}.vtk" for k in range(4)]


def test_register_adds_the_command_to_a_group(run, tmp_path):
    group = click.Group("sphpipe")
    register(group)
    assert group.commands == {"export": export_cmd}
    r = CliRunner().invoke(group, ["export", str(run), "-o", str(tmp_path), "--frames", "3",
                                   "--format", "CSV", "--no-progress"])
    assert r.exit_code == 0, r.output
    assert os.listdir(tmp_path) == ["particles_000003.csv"]


@pytest.fixture(scope="module")
def not_frames(tmp_path_factory):
    folder = tmp_path_factory.mktemp("not_frames")
    text = folder / "notes.h5"
    text.write_text("not HDF5\n")
    foreign = folder / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.zeros(3)
    return text, foreign


@pytest.mark.parametrize("case", ["format-xyz", "format-bgeo", "missing", "text", "foreign",
                                  "folder", "step-0", "letters", "out-of-range", "none-selected",
                                  "four-parts", "output-is-a-file"])
def test_bad_input_is_one_line_exit_2_and_no_output(run, not_frames, tmp_path, case):
    text, foreign = not_frames
    out = tmp_path / "out"
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    frames, args, needles = {
        "format-xyz": (run, ["--format", "xyz"], ["--format xyz", "vtk, vtu, ply, csv"]),
        "format-bgeo": (run, ["--format", "bgeo"], ["--format bgeo: not available",
                                                    "pysplashsurf", "partio"]),
        "missing": (tmp_path / "nope.h5", [], [str(tmp_path / "nope.h5"), "no such file"]),
        "text": (text, [], [str(text), "not an HDF5 file"]),
        "foreign": (foreign, [], [str(foreign), "not a sphpipe frame file"]),
        "folder": (tmp_path, [], [str(tmp_path), "is a folder"]),
        "step-0": (run, ["--frames", "0:4:0"], [str(run), "--frames 0:4:0", "START:STOP:STEP"]),
        "letters": (run, ["--frames", "a:b"], [str(run), "--frames a:b", "START:STOP:STEP"]),
        "out-of-range": (run, ["--frames", "4"], [str(run), "--frames 4", "frames 0..3"]),
        "none-selected": (run, ["--frames", "10:20"], [str(run), "selects no frame"]),
        "four-parts": (run, ["--frames", "0:1:1:1"], [str(run), "START:STOP:STEP"]),
        "output-is-a-file": (run, [], [str(blocker / "out"), "cannot make the output folder"]),
    }[case]
    if case == "output-is-a-file":
        out = blocker / "out"
    before = sorted(os.listdir(tmp_path))
    r = _cli([frames, "-o", out, "--no-progress", *args])
    assert r.exit_code == 2, r.output
    assert isinstance(r.exception, SystemExit)  # no traceback
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert r.stdout == ""
    assert not out.exists()
    assert sorted(os.listdir(tmp_path)) == before


def test_the_library_raises_one_line_errors(run, tmp_path):
    with pytest.raises(ExportError, match=r"^--format obj: expected one of vtk, vtu, ply, csv, usd$"):
        export_particles(run, tmp_path / "x", "obj")
    with pytest.raises(FormatError, match=r"selects no frame"):
        export_particles(run, tmp_path / "x", "vtk", frames="5:")
    assert not (tmp_path / "x").exists()


def test_a_damaged_frame_is_named_and_skipped_and_the_others_written(run, tmp_path):
    copy = tmp_path / "damaged.h5"
    shutil.copy(run, copy)
    with h5py.File(copy, "r+") as f:
        del f["frames/000002/density"]
    out = tmp_path / "out"
    r = _cli([copy, "-o", out, "--format", "vtu", "--no-progress"])
    assert r.exit_code == 1, r.output
    assert r.stderr == f"error: {copy}: frame 2: no dataset density; skipped\n"
    assert r.stdout == f"wrote 3 frames as particles_NNNNNN.vtu in {out}\n"
    assert sorted(os.listdir(out)) == [f"particles_{k:06d}.vtu" for k in (0, 1, 3)]
