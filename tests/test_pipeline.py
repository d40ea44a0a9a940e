"""`sphpipe run` end to end on a coarse scene, its resumption, and the XDMF index.

The scene (tests/golden_cases.py SCENE) is two small blocks of water at 300 K and 270 K,
0.1 s at 40 fps (5 frames, 152 particles), rendered at 320 x 240; the last image is
compared with tests/golden/scene_warm_cold.png (threshold and its source: test_render.py).
"""

import os
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

import golden_cases as g

pv = pytest.importorskip("pyvista")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = str(tmp_path_factory.mktemp("pipeline"))
    r = g.run_scene(d)
    assert r.returncode == 0, r.stderr
    return d, r


def _files(d):
    out = {}
    for root, _, names in os.walk(os.path.join(d, "out")):
        for n in names:
            p = os.path.join(root, n)
            out[os.path.relpath(p, d)] = os.stat(p).st_mtime_ns
    return out


def test_one_command_gives_frames_meshes_images_and_a_movie(run_dir):
    import imageio.v3 as iio

    d, r = run_dir
    out = os.path.join(d, "out")
    with h5py.File(os.path.join(out, "warm_cold.h5"), "r") as f:
        assert len(f["frames"]) == g.SCENE_FRAMES and bool(f.attrs["complete"])
    meshes = sorted(n for n in os.listdir(os.path.join(out, "meshes")) if n.endswith(".vtu"))
    assert meshes == [f"frame_{k:06d}.vtu" for k in range(g.SCENE_FRAMES)]
    pngs = sorted(n for n in os.listdir(os.path.join(out, "png")) if n.endswith(".png"))
    assert pngs == [f"frame_{k:06d}.png" for k in range(g.SCENE_FRAMES)]
    movie = list(iio.imiter(os.path.join(out, "png", "movie.mp4")))
    assert len(movie) == g.SCENE_FRAMES and movie[0].shape[:2] == (240, 320)
    assert r.stdout.strip().splitlines()[-1] == "movie: out/png/movie.mp4"


def test_second_run_does_nothing_and_says_so(run_dir):
    d, _ = run_dir
    before = _files(d)
    r = g.run_scene(d)
    assert r.returncode == 0, r.stderr
    assert "nothing to do: every stage is up to date" in r.stdout
    assert "simulate    up to date" in r.stdout
    assert _files(d) == before, "an up-to-date run must not touch any file"


def test_last_image_matches_the_golden_scene(run_dir):
    d, _ = run_dir
    err = pv.compare_images(os.path.join(g.GOLDEN, "scene_warm_cold.png"), g.scene_png(d))
    print(f"\nscene_warm_cold: compare_images = {err:.2f}")
    assert err <= 5.0


def test_cut_away_image_matches_its_golden(run_dir):
    """The same run drawn with --clip: the cut through the warm and the cold block shows
    their particles coloured by temperature (tests/golden/scene_warm_cold_clip.png)."""
    d, _ = run_dir
    err = pv.compare_images(os.path.join(g.GOLDEN, "scene_warm_cold_clip.png"), g.clip_png(d))
    print(f"\nscene_warm_cold_clip: compare_images = {err:.2f}")
    assert err <= 5.0


def test_changed_scene_resimulates(run_dir, tmp_path):
    """A different scene text makes the frame file stale: simulate runs again."""
    import shutil

    d, _ = run_dir
    copy = str(tmp_path / "copy")
    shutil.copytree(d, copy)
    path = os.path.join(copy, "warm_cold.toml")
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text.replace("temperature = 270.0", "temperature = 275.0"))
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "sphpipe.cli", "run", "warm_cold.toml", "-o",
                        "out"], cwd=copy, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "simulate    5 frames" in r.stdout and "nothing to do" not in r.stdout


def test_shorter_resimulation_leaves_no_stale_meshes_images_or_movie_frames(run_dir, tmp_path):
    """Issue 18: `run` again with a shorter duration (and another start velocity) into
    the same folder: the series, the meshes, the images and the movie hold exactly the
    new run's frames (they held the old run's beyond them: 5 new + 26 stale of 31)."""
    import json
    import shutil
    import subprocess
    import sys

    import imageio.v3 as iio

    d, _ = run_dir
    copy = str(tmp_path / "copy")
    shutil.copytree(d, copy)
    r = subprocess.run([sys.executable, "-m", "sphpipe.cli", "run", "warm_cold.toml", "-o",
                        "out", "--no-progress", "--set", "simulation.duration=0.05",
                        "--set", "objects.0.velocity=[0.2, 0, 0]"],
                       cwd=copy, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    new = 3  # floor(0.05 * 40) + 1
    assert new < g.SCENE_FRAMES
    out = os.path.join(copy, "out")
    with h5py.File(os.path.join(out, "warm_cold.h5"), "r") as f:
        assert len(f["frames"]) == new
    want = [f"frame_{k:06d}" for k in range(new)]
    meshes = sorted(n[:-4] for n in os.listdir(os.path.join(out, "meshes")) if n.endswith(".vtu"))
    assert meshes == want
    with open(os.path.join(out, "meshes", "surface.vtu.series")) as fh:
        assert [e["name"] for e in json.load(fh)["files"]] == [f"{n}.vtu" for n in want]
    pngs = sorted(n[:-4] for n in os.listdir(os.path.join(out, "png")) if n.endswith(".png"))
    assert pngs == want
    assert len(list(iio.imiter(os.path.join(out, "png", "movie.mp4")))) == new


def test_xdmf_references_only_datasets_that_exist(run_dir):
    """ParaView's XDMF: the index parses as XML, every DataItem names a dataset of the HDF5
    file with the stated dimensions, there is one timed grid per frame, and VTK's XDMF
    reader (the one ParaView uses) returns frame 3's positions exactly."""
    d, _ = run_dir
    out = os.path.join(d, "out")
    tree = ET.parse(os.path.join(out, "warm_cold.xdmf"))
    items = tree.getroot().iter("DataItem")
    n = 0
    with h5py.File(os.path.join(out, "warm_cold.h5"), "r") as f:
        for it in items:
            fname, _, path = it.text.strip().partition(":")
            assert fname == "warm_cold.h5"
            assert path in f, path
            assert tuple(int(v) for v in it.get("Dimensions").split()) == f[path].shape
            n += 1
        times = [float(t.get("Value")) for t in tree.getroot().iter("Time")]
        assert times == pytest.approx([f["frames"][k].attrs["time"] for k in sorted(f["frames"])])
        want = f["frames/000003/position"][()]
    assert n > 8 * g.SCENE_FRAMES
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as S
    from vtkmodules.vtkIOXdmf2 import vtkXdmfReader

    rd = vtkXdmfReader()
    rd.SetFileName(os.path.join(out, "warm_cold.xdmf"))
    rd.UpdateInformation()
    steps = rd.GetOutputInformation(0).Get(S.TIME_STEPS())
    assert len(steps) == g.SCENE_FRAMES
    rd.UpdateTimeStep(steps[3])
    block = rd.GetOutputDataObject(0).GetBlock(0)
    got = vtk_to_numpy(block.GetPoints().GetData())
    np.testing.assert_array_equal(got, want)
    assert block.GetNumberOfCells() == len(want)


def test_xdmf_gives_every_particle_its_vertex_cell(run_dir):
    """ParaView's default reader (Xdmf3) makes no cells of a Polyvertex topology without
    its connectivity (checked with ParaView 5.11: 0 cells, an empty view); every grid's
    topology therefore names the file's vertex_index, 0..n-1, one cell per particle.
    `make paraview-check` opens the file in ParaView itself."""
    d, _ = run_dir
    out = os.path.join(d, "out")
    tree = ET.parse(os.path.join(out, "warm_cold.xdmf"))
    with h5py.File(os.path.join(out, "warm_cold.h5"), "r") as f:
        grids = [gr for gr in tree.getroot().iter("Grid") if gr.get("GridType") == "Uniform"]
        assert len(grids) == g.SCENE_FRAMES + 1  # the frames and the walls
        for gr in grids:
            top = gr.find("Topology")
            n = int(top.get("NumberOfElements"))
            (item,) = top.findall("DataItem")
            path = item.text.strip().partition(":")[2]
            assert path.endswith("/vertex_index")
            np.testing.assert_array_equal(f[path][()], np.arange(n))
            assert n == f[gr.find("Geometry/DataItem").text.strip().partition(":")[2]].shape[0]


def test_vtu_series_opens_with_every_vertex_array_in_vtks_own_reader(run_dir):
    """meshes/surface.vtu.series (the default --format vtu writes it) lists one VTU per frame with increasing times, and VTK's XML reader (the one
    ParaView's .series reader wraps) gets triangles and every vertex array of each:
    temperature, phase, object_id, velocity (3) and Normals (3). ParaView's PLY reader
    drops the attributes, which is why VTU is the default (README)."""
    import json

    from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader

    d, _ = run_dir
    meshes = os.path.join(d, "out", "meshes")
    with open(os.path.join(meshes, "surface.vtu.series")) as fh:
        files = json.load(fh)["files"]
    assert len(files) == g.SCENE_FRAMES
    times = [e["time"] for e in files]
    assert times == sorted(times) and len(set(times)) == len(times)
    want = {"temperature": 1, "phase": 1, "object_id": 1, "velocity": 3, "Normals": 3}
    for e in files:
        r = vtkXMLUnstructuredGridReader()
        r.SetFileName(os.path.join(meshes, e["name"]))
        r.Update()
        grid = r.GetOutput()
        assert grid.GetNumberOfCells() > 100 and grid.GetNumberOfPoints() > 50
        assert grid.GetCellType(0) == 5  # VTK_TRIANGLE
        pd = grid.GetPointData()
        got = {pd.GetArrayName(i): pd.GetArray(i).GetNumberOfComponents()
               for i in range(pd.GetNumberOfArrays())}
        assert got == want, e["name"]
        normals = np.array([pd.GetArray("Normals").GetTuple3(i) for i in range(0, 50)])
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)


def test_frames_and_fps_limit_reconstruct_render_and_the_movie(run_dir, tmp_path):
    """`run --frames 1:3 --fps 10` beside a finished simulation: the simulation is up to
    date (it always runs whole), only frames 1 and 2 are reconstructed and drawn, and the
    movie holds those two at 10 frames per second."""
    import shutil
    import subprocess
    import sys

    import imageio.v3 as iio

    d, _ = run_dir
    copy = tmp_path / "copy"
    (copy / "out").mkdir(parents=True)
    shutil.copy(os.path.join(d, "warm_cold.toml"), copy)
    for name in ("warm_cold.h5", "warm_cold.xdmf"):
        shutil.copy(os.path.join(d, "out", name), copy / "out")
    r = subprocess.run([sys.executable, "-m", "sphpipe.cli", "run", "warm_cold.toml", "-o",
                        "out", "--no-progress", "--frames", "1:3", "--fps", "10"],
                       cwd=copy, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "simulate    up to date" in r.stdout
    meshes = sorted({n.split(".")[0] for n in os.listdir(copy / "out" / "meshes")
                     if n.startswith("frame_")})
    assert meshes == ["frame_000001", "frame_000002"]
    pngs = sorted(n for n in os.listdir(copy / "out" / "png") if n.endswith(".png"))
    assert pngs == ["frame_000001.png", "frame_000002.png"]
    movie = str(copy / "out" / "png" / "movie.mp4")
    assert len(list(iio.imiter(movie))) == 2
    assert iio.immeta(movie)["fps"] == pytest.approx(10.0)
