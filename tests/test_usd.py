"""USD output (sphpipe/io/usd.py): `sphpipe reconstruct --format usd` and `sphpipe export
--format usd`, read back with pxr (usd-core).

The run is test_export's: a water pool, an elastic wax cube and a nozzle whose particles
wait (phase 4) and leave five at a time, four frames at 50 fps (frames 0-3), so the
surface has a liquid and a solid part and the particle count grows per frame.

Facts asserted: surface.usdc's time samples are the frames (count and codes); per frame
its points, triangles and normals equal the VTU's to float32 precision (bit for bit:
both are float32) and every primvar equals the VTU's point attribute; the stage's fps,
frame range, metersPerUnit and upAxis; --by phase gives a liquid and a solid prim; the
.usdc is rewritten only when a mesh changed; the particles' time samples and primvars
equal the frame file's datasets, waiting particles left out; without pxr, or with a
bad format, one line and nothing written. A Blender import test runs where bpy is
installed (`make test-blender`).
"""

import os
import subprocess
import sys

import h5py
import meshio
import numpy as np
import pytest
from cli_helpers import cli_here
from test_export import ATTRIBUTES, IN_SCENE, SCENE

from sphpipe.io.frames import FRAME_FIELDS, PHASE_WAITING
from sphpipe.scene import load_scene
from sphpipe.sim.run import simulate

pxr = pytest.importorskip("pxr", reason="usd-core is not installed (pip install 'sphpipe[usd]')")
from pxr import Sdf, Usd, UsdGeom  # noqa: E402

FPS = 50.0
FRAMES = [0, 1, 2, 3]
MISSING = "error: usd needs usd-core: pip install 'sphpipe[usd]'"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("usd_run")
    scene = folder / "usd_test.toml"
    scene.write_text(SCENE)
    out = folder / "run.h5"
    result = simulate(load_scene(scene), out)
    assert result.error is None and result.frames == 4
    return out


@pytest.fixture(scope="module")
def surfaces(run, tmp_path_factory):
    """A reconstruct --format vtu,usd of every frame: (folder, result)."""
    from sphpipe.surface.run import reconstruct_file

    out = tmp_path_factory.mktemp("usd_meshes")
    r = reconstruct_file(run, out, fmt="vtu,usd")
    return out, r


def _open(path):
    """A stage of the file as it is now (an anonymous layer: Usd.Stage.Open would reuse
    the layer of a stage still open on the same path, read before a rewrite)."""
    layer = Sdf.Layer.OpenAsAnonymous(str(path))
    assert layer is not None
    stage = Usd.Stage.Open(layer)
    assert stage is not None
    return stage


def _check_stage(stage, first, last):
    assert stage.GetTimeCodesPerSecond() == FPS
    assert stage.GetFramesPerSecond() == FPS
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (first, last)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0


def _primvars(prim):
    return {pv.GetPrimvarName(): pv for pv in UsdGeom.PrimvarsAPI(prim).GetAuthoredPrimvars()}


def _check_mesh_equals_vtus(mesh, vtus, samples=None):
    """Every time sample of ``mesh`` equals the VTU of its frame ({frame: path});
    ``samples``: its time codes, when there are more (frames without a VTU to read)."""
    samples = samples or sorted(vtus)
    attrs = [mesh.GetPointsAttr(), mesh.GetFaceVertexCountsAttr(),
             mesh.GetFaceVertexIndicesAttr(), mesh.GetNormalsAttr(), mesh.GetExtentAttr()]
    for a in attrs:
        assert a.GetTimeSamples() == samples, a.GetName()
    assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex
    assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    pvs = _primvars(mesh.GetPrim())
    for k, path in vtus.items():
        m = meshio.read(path)
        t = Usd.TimeCode(k)
        points = np.array(mesh.GetPointsAttr().Get(t))
        tris = m.cells_dict["triangle"]
        assert points.dtype == np.float32 and m.points.dtype == np.float32
        np.testing.assert_array_equal(points, m.points)
        counts = np.array(mesh.GetFaceVertexCountsAttr().Get(t))
        assert len(counts) == len(tris) > 50 and np.all(counts == 3)
        np.testing.assert_array_equal(
            np.array(mesh.GetFaceVertexIndicesAttr().Get(t)).reshape(-1, 3), tris)
        normals = np.array(mesh.GetNormalsAttr().Get(t))
        np.testing.assert_array_equal(normals, m.point_data["Normals"])
        np.testing.assert_array_equal(np.array(mesh.GetExtentAttr().Get(t)),
                                      [m.points.min(axis=0), m.points.max(axis=0)])
        # the triangles wind the way the normals point (rightHanded, USD's default)
        assert mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.rightHanded
        p = m.points.astype(np.float64)
        face = np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]])
        assert np.mean(np.sum(face * normals[tris[:, 0]], axis=1) > 0) > 0.95
        want = {n: a for n, a in m.point_data.items() if n != "Normals"}
        assert sorted(pvs) == sorted(want) == ["object_id", "phase", "temperature",
                                               "velocity"]
        for name, a in want.items():
            pv = pvs[name]
            assert pv.GetInterpolation() == UsdGeom.Tokens.vertex
            assert pv.GetAttr().GetTimeSamples() == samples
            got = np.array(pv.Get(t))
            assert got.shape == a.shape, name  # velocity: one (V, 3) vector primvar
            assert got.dtype == a.dtype, name
            np.testing.assert_array_equal(got, a, err_msg=name)
    assert str(pvs["velocity"].GetTypeName()) == "vector3f[]"


def test_surface_usdc_holds_every_frames_mesh_as_time_samples(surfaces):
    out, r = surfaces
    assert r["written"] == 4 and r["bad"] == []
    assert r["usd"] == os.path.join(str(out), "surface.usdc")
    names = sorted(os.listdir(out))
    assert names == sorted([f"frame_{k:06d}.vtu{s}" for k in FRAMES for s in ("", ".json")]
                           + ["surface.usdc", "surface.usdc.json", "surface.vtu.series"])
    with open(out / "surface.usdc", "rb") as fh:
        assert fh.read(8) == b"PXR-USDC"  # the binary crate format
    stage = _open(out / "surface.usdc")
    _check_stage(stage, 0, 3)
    assert str(stage.GetDefaultPrim().GetPath()) == "/surfaces"
    meshes = [str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert meshes == ["/surfaces/surface"]
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/surfaces/surface"))
    _check_mesh_equals_vtus(mesh, {k: out / f"frame_{k:06d}.vtu" for k in FRAMES})


def _cli(args, cwd):
    return subprocess.run([sys.executable, "-m", "sphpipe.cli", *map(str, args), "--no-progress"],
                          cwd=cwd, capture_output=True, text=True, timeout=300)


def test_by_phase_gives_a_liquid_and_a_solid_prim_and_usd_alone_writes_vtus(run, tmp_path):
    out = tmp_path / "m"
    r = _cli(["reconstruct", run, "-o", out, "--format", "usd", "--by", "phase"], tmp_path)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert r.stdout.startswith("wrote 8 meshes, skipped 0 up to date")
    stage = _open(out / "surface.usdc")
    _check_stage(stage, 0, 3)
    meshes = sorted(str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    assert meshes == ["/surfaces/liquid", "/surfaces/solid"]
    for part in ("liquid", "solid"):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(f"/surfaces/{part}"))
        # --format usd alone: the per-frame meshes are VTUs (the .usdc is built from them)
        _check_mesh_equals_vtus(mesh, {k: out / f"frame_{k:06d}_{part}.vtu" for k in FRAMES})
    solid = np.array(_primvars(stage.GetPrimAtPath("/surfaces/solid"))["phase"].Get(0))
    liquid = np.array(_primvars(stage.GetPrimAtPath("/surfaces/liquid"))["phase"].Get(0))
    assert set(np.unique(solid)) == {1} and 1 not in set(np.unique(liquid))


def test_the_usdc_is_rewritten_only_when_a_mesh_changed(run, tmp_path):
    from sphpipe.surface.run import reconstruct_file

    out = tmp_path / "m"
    reconstruct_file(run, out, fmt="ply,usd", frames="1:4:2")
    usdc = out / "surface.usdc"
    assert not any(n.endswith(".vtu") for n in os.listdir(out))  # built from the PLYs
    stage = _open(usdc)
    _check_stage(stage, 1, 3)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/surfaces/surface"))
    assert mesh.GetPointsAttr().GetTimeSamples() == [1.0, 3.0]
    stamp = (usdc.read_bytes(), os.stat(usdc).st_mtime_ns)
    r = reconstruct_file(run, out, fmt="ply,usd", frames="1:4:2")
    assert r["skipped"] == 2 and (usdc.read_bytes(), os.stat(usdc).st_mtime_ns) == stamp
    # one more frame: the .usdc, rebuilt whole, holds the three meshes in the folder
    reconstruct_file(run, out, fmt="ply,usd", frames="0")
    stage = _open(usdc)
    _check_stage(stage, 0, 3)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/surfaces/surface"))
    assert mesh.GetPointsAttr().GetTimeSamples() == [0.0, 1.0, 3.0]
    ply = meshio.read(out / "frame_000003.ply")
    np.testing.assert_array_equal(np.array(mesh.GetPointsAttr().Get(3)), ply.points)
    np.testing.assert_array_equal(np.array(_primvars(mesh.GetPrim())["temperature"].Get(3)),
                                  ply.point_data["temperature"])
    # other parameters rewrite the meshes, and so the .usdc
    before = np.array(mesh.GetPointsAttr().Get(3))
    reconstruct_file(run, out, fmt="ply,usd", smooth_iterations=3)
    stage = _open(usdc)
    after = np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/surfaces/surface"))
                     .GetPointsAttr().Get(3))
    assert after.shape == before.shape and not np.array_equal(after, before)
    assert not [n for n in os.listdir(out) if "partial" in n]


@pytest.fixture(scope="module")
def truth(run):
    with h5py.File(run, "r") as f:
        spacing = float(f.attrs["particle_spacing"])
        const = {k: f["particles"][k][()] for k in ("mass", "material")}
        walls = f["boundary/position"][()], f["boundary/phase"][()]
        frames = []
        for k in FRAMES:
            g = f["frames"][f"{k:06d}"]
            data = {name: g[name][()] for name in FRAME_FIELDS}
            data.update(const, id=np.arange(len(const["mass"]), dtype=np.int32))
            frames.append((data["phase"] != PHASE_WAITING, data))
    return spacing, frames, walls


def test_the_particle_export_is_one_time_sampled_points_prim(run, truth, tmp_path):
    from sphpipe.io.export import export_particles

    spacing, frames, (walls, wall_phase) = truth
    r = export_particles(run, tmp_path, "usd", boundary=True)
    assert sorted(os.listdir(tmp_path)) == ["boundary.usdc", "particles.usdc"]
    assert r["files"] == [str(tmp_path / "particles.usdc"), str(tmp_path / "boundary.usdc")]
    assert r["frames"] == FRAMES and r["points"] == IN_SCENE and r["written"] == 2
    stage = _open(tmp_path / "particles.usdc")
    _check_stage(stage, 0, 3)
    pts = UsdGeom.Points(stage.GetPrimAtPath("/particles"))
    assert stage.GetDefaultPrim() == pts.GetPrim()
    for a in (pts.GetPointsAttr(), pts.GetVelocitiesAttr(), pts.GetWidthsAttr()):
        assert a.GetTimeSamples() == FRAMES, a.GetName()
    pvs = _primvars(pts.GetPrim())
    assert sorted(pvs) == sorted(ATTRIBUTES)
    for k, (keep, data) in zip(FRAMES, frames):
        t = Usd.TimeCode(k)
        points = np.array(pts.GetPointsAttr().Get(t))
        assert points.shape == (IN_SCENE[k], 3)  # waiting particles left out
        np.testing.assert_array_equal(points, data["position"][keep])
        np.testing.assert_array_equal(np.array(pts.GetVelocitiesAttr().Get(t)),
                                      data["velocity"][keep])
        widths = np.array(pts.GetWidthsAttr().Get(t))
        assert len(widths) == IN_SCENE[k] and np.all(widths == np.float32(spacing))
        for name in ATTRIBUTES:
            assert pvs[name].GetAttr().GetTimeSamples() == FRAMES, name
            want = data[name][keep]
            got = np.array(pvs[name].Get(t)).reshape(want.shape)
            np.testing.assert_array_equal(got, want, err_msg=name)
        np.testing.assert_array_equal(np.array(pvs["id"].Get(t)), np.flatnonzero(keep))
    assert str(pvs["mass"].GetTypeName()) == "double[]"
    assert str(pvs["velocity"].GetTypeName()) == "vector3f[]"
    walls_stage = _open(tmp_path / "boundary.usdc")
    b = UsdGeom.Points(walls_stage.GetPrimAtPath("/boundary"))
    assert b.GetPointsAttr().GetTimeSamples() == []  # never moves: one time-less value
    np.testing.assert_array_equal(np.array(b.GetPointsAttr().Get()), walls)
    np.testing.assert_array_equal(np.array(_primvars(b.GetPrim())["phase"].Get()), wall_phase)


def test_export_usd_on_the_command_line_and_a_frame_slice(run, truth, tmp_path):
    r = _cli(["export", run, "-o", "p", "--format", "usd", "--frames", "1:4:2"], tmp_path)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert r.stdout == "wrote 2 frames as particles.usdc in p\n"
    stage = _open(tmp_path / "p" / "particles.usdc")
    _check_stage(stage, 1, 3)
    pts = UsdGeom.Points(stage.GetPrimAtPath("/particles"))
    assert pts.GetPointsAttr().GetTimeSamples() == [1.0, 3.0]
    keep, data = truth[1][3]
    np.testing.assert_array_equal(np.array(pts.GetPointsAttr().Get(3)), data["position"][keep])


@pytest.mark.parametrize("command", ["reconstruct", "export"])
def test_without_usd_core_one_line_and_nothing_written(run, tmp_path, capsys, monkeypatch,
                                                       command):
    monkeypatch.setitem(sys.modules, "pxr", None)  # import pxr now raises ImportError
    r = cli_here([command, run, "-o", tmp_path / "out", "--format", "vtu,usd", "--no-progress"]
                 if command == "reconstruct" else
                 [command, run, "-o", tmp_path / "out", "--format", "usd", "--no-progress"],
                 capsys, monkeypatch, tmp_path)
    assert "Traceback" not in r.stderr
    assert (r.returncode, r.stdout, r.stderr) == (2, "", MISSING + "\n")
    assert not (tmp_path / "out").exists()


def test_a_bad_format_is_one_line(run, tmp_path, capsys, monkeypatch):
    r = cli_here(["reconstruct", run, "-o", tmp_path / "out", "--format", "vtu,usdz"],
                 capsys, monkeypatch, tmp_path)
    assert r.returncode == 2 and r.stdout == "" and "Traceback" not in r.stderr
    assert r.stderr.splitlines() == [
        "error: --format vtu,usdz: expected one of vtu, ply, vtk, obj, stl or several of "
        "them, comma-separated, each once (e.g. ply,vtu)"]
    r = cli_here(["export", run, "-o", tmp_path / "out", "--format", "usdz"],
                 capsys, monkeypatch, tmp_path)
    assert (r.returncode, r.stdout) == (2, "")
    assert r.stderr == "error: --format usdz: expected one of vtk, vtu, ply, csv, usd\n"
    assert not (tmp_path / "out").exists()


def test_blender_imports_the_surface(surfaces):
    """Blender (bpy, `make test-blender`) imports surface.usdc: the scene's frame range
    from the stage, per frame the mesh's vertex count and its attributes by name."""
    bpy = pytest.importorskip("bpy", reason="bpy (Blender as a module) is not installed: "
                                            "make test-blender")
    out, _ = surfaces
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert bpy.ops.wm.usd_import(filepath=str(out / "surface.usdc")) == {"FINISHED"}
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (0, 3)
    meshes = [o for o in scene.objects if o.type == "MESH"]
    assert [o.name for o in meshes] == ["surface"]  # the prim's name
    obj = meshes[0]
    for k in FRAMES:
        scene.frame_set(k)
        mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
        vtu = meshio.read(out / f"frame_{k:06d}.vtu")
        assert len(mesh.vertices) == len(vtu.points)
        assert {"temperature", "phase", "object_id", "velocity"} <= set(mesh.attributes.keys())


def test_a_frame_without_a_part_is_an_empty_sample(run, tmp_path):
    """Frame 0 with the wax cube's particles waiting (phase 4, never meshed): the solid
    prim's frame 0 has no points, faces or primvar values, frames 1-3 its VTUs'."""
    import shutil

    from sphpipe.surface.run import reconstruct_file

    copy = tmp_path / "no_solid_at_0.h5"
    shutil.copy(run, copy)
    with h5py.File(copy, "r+") as f:
        phase = f["frames/000000/phase"][()]
        phase[phase == 1] = PHASE_WAITING
        f["frames/000000/phase"][...] = phase
    out = tmp_path / "m"
    reconstruct_file(copy, out, fmt="vtu,usd", by="phase")
    stage = _open(out / "surface.usdc")
    solid = UsdGeom.Mesh(stage.GetPrimAtPath("/surfaces/solid"))
    assert solid.GetPointsAttr().GetTimeSamples() == FRAMES
    assert len(solid.GetPointsAttr().Get(0)) == 0
    assert len(solid.GetFaceVertexIndicesAttr().Get(0)) == 0
    pvs = _primvars(solid.GetPrim())
    assert sorted(pvs) == ["object_id", "phase", "temperature", "velocity"]
    for name, pv in pvs.items():
        assert pv.GetAttr().GetTimeSamples() == FRAMES and len(pv.Get(0)) == 0, name
    _check_mesh_equals_vtus(solid, {k: out / f"frame_{k:06d}_solid.vtu" for k in FRAMES[1:]},
                            samples=FRAMES)


def test_the_formats_travel_to_worker_processes_with_the_usd_request():
    """parse_formats' MeshFormats survives pickling (--workers, Dask tasks), and usd
    adds vtu only when no format asked for keeps the vertex attributes."""
    import pickle

    from sphpipe.surface.run import parse_formats

    for text, formats, source in (("usd", ("vtu",), "vtu"), ("vtu,usd", ("vtu",), "vtu"),
                                  ("ply,usd", ("ply",), "ply"),
                                  ("obj,usd,stl", ("obj", "stl", "vtu"), "vtu"),
                                  ("vtk,ply,usd", ("vtk", "ply"), "ply")):
        f = pickle.loads(pickle.dumps(parse_formats(text)))
        assert (tuple(f), f.usd, f.source) == (formats, True, source), text
    f = pickle.loads(pickle.dumps(parse_formats("vtu,ply")))
    assert (tuple(f), f.usd, f.source) == (("vtu", "ply"), False, None)
