"""The frame file contract (sphpipe/io/frames.py, docs/frames.md) on a tiny real run.

A scene of two small boxes (two materials, 155 particles at spacing 0.02 m) is run
in-process for 0.05 s at 100 fps: six frames, well under a second once Numba's cache
is warm. The scene file says spacing 0.04 m and 1 s; the run uses ``scale=2`` and the
override ``simulation.duration=0.05``, so the test also sees that the file records the
*scaled* spacing, the scale and the overrides next to the untouched scene text.
"""

import math
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

import sphpipe
from sphpipe.identity import run_key, stored_run_key
from sphpipe.io.frames import FORMAT_VERSION, FRAME_FIELDS, info
from sphpipe.scene import load_scene
from sphpipe.sim.run import simulate

DOC = Path(__file__).resolve().parent.parent / "docs" / "frames.md"

# Non-ASCII text and comments on purpose: the file must keep the scene text verbatim.
SCENE = """\
# Two boxes side by side; the second one moves and is a lighter liquid.
name = "two_boxes"
description = "Würfel und Öl — a tiny frame-file test"

[simulation]
duration = 1.0          # overridden to 0.05 s by the test
fps = 100
particle_spacing = 0.04  # divided by --scale 2 -> 0.02 m
gravity = [0.0, 0.0, -9.81]

[container]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.2, 0.2]
open_top = true

[materials.water]
rest_density = 1000.0
gas_constant = 100.0

[materials.oil]
rest_density = 800.0
gas_constant = 100.0

[[objects]]
name = "cube"
shape = "box"
material = "water"
temperature = 300.0
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.1]

[[objects]]
name = "slab"
shape = "box"
material = "oil"
velocity = [0.1, 0.0, 0.0]
min = [0.1, 0.0, 0.0]
max = [0.16, 0.1, 0.04]
"""

SCALE = 2.0
SPACING = 0.04 / SCALE
OVERRIDES = ("simulation.duration=0.05",)
DURATION, FPS = 0.05, 100.0
N_FRAMES = math.floor(DURATION * FPS + 1e-9) + 1  # 6
# (object id, material index, lower corner, upper corner, velocity, temperature)
OBJECTS = [
    (0, 0, (0.0, 0.0, 0.0), (0.1, 0.1, 0.1), (0.0, 0.0, 0.0), 300.0),
    (1, 1, (0.1, 0.0, 0.0), (0.16, 0.1, 0.04), (0.1, 0.0, 0.0), 293.15),
]
VEC_FIELDS = {"position", "velocity"}
FLOAT_FIELDS = {"position", "velocity", "density", "pressure", "temperature", "strain"}
INT_FIELDS = {"phase": np.int8, "object_id": np.int32, "body_id": np.int32}


def _run(folder):
    folder.mkdir(parents=True, exist_ok=True)
    scene = folder / "two_boxes.toml"
    scene.write_text(SCENE, encoding="utf-8")
    loaded = load_scene(scene, scale=SCALE, overrides=OVERRIDES)
    out = folder / "frames.h5"
    result = simulate(loaded, out)
    return scene, out, result


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("run_a"))


@pytest.fixture(scope="module")
def h5(run):
    with h5py.File(run[1], "r") as f:
        yield f


def _frames(f):
    return [f["frames"][name] for name in sorted(f["frames"])]


def test_run_completes(run):
    _, out, result = run
    assert result.error is None
    assert result.frames == N_FRAMES
    assert result.particles == 125 + 30
    assert result.path == str(out)
    assert abs(result.time - DURATION) < 1e-9


def test_root_attributes(run, h5):
    scene, _, _ = run
    a = h5.attrs
    assert a["format"] == "sphpipe-frames"
    assert a["format_version"] == FORMAT_VERSION == 2
    assert a["sphpipe_version"] == sphpipe.__version__
    assert a["scene"] == scene.read_text(encoding="utf-8") == SCENE  # verbatim, not overridden
    assert a["scene_name"] == "two_boxes"
    assert a["particle_spacing"] == SPACING  # the scaled spacing
    assert a["smoothing_radius"] == pytest.approx(2.0 * SPACING)  # default smoothing_ratio 2
    assert a["units"] == "SI"
    assert a["scale"] == SCALE
    assert a["overrides"] == "\n".join(OVERRIDES)
    assert list(a["material_names"]) == ["water", "oil"]
    np.testing.assert_array_equal(a["container_min"], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(a["container_max"], [0.2, 0.2, 0.2])
    assert bool(a["complete"]) is True


def test_the_frame_file_holds_its_runs_key(run, h5):
    """identity.run_key: what the frame file stores is what the pipeline compares (an
    up-to-date run is skipped); another override, scale or version is another run."""
    scene, _, _ = run
    key = run_key(load_scene(scene, scale=SCALE, overrides=OVERRIDES))
    assert stored_run_key(h5.attrs) == key
    assert key["overrides"] == "\n".join(OVERRIDES) and key["scale"] == SCALE
    assert run_key(load_scene(scene, scale=SCALE)) != key
    assert run_key(load_scene(scene, scale=1.0, overrides=OVERRIDES)) != key
    assert stored_run_key(dict(h5.attrs, sphpipe_version="0.0.0")) != key
    assert stored_run_key({k: v for k, v in h5.attrs.items() if k != "scale"}) is None


def test_frame_names_are_consecutive_six_digits(h5):
    names = list(h5["frames"].keys())
    assert len(names) == N_FRAMES
    assert sorted(names) == [f"{k:06d}" for k in range(N_FRAMES)]
    assert all(re.fullmatch(r"\d{6}", n) for n in names)


def test_frame_attributes(h5):
    steps = []
    for k, g in enumerate(_frames(h5)):
        assert set(g.attrs) >= {"time", "step", "dt"}
        assert abs(g.attrs["time"] - k / FPS) <= 1e-9, (k, g.attrs["time"])
        steps.append(int(g.attrs["step"]))
        if k == 0:
            assert g.attrs["step"] == 0 and g.attrs["dt"] == 0.0
        else:
            assert 0.0 < g.attrs["dt"] <= 1e-3 + 1e-15  # default dt_max
    assert all(b > a for a, b in zip(steps, steps[1:])), steps


def test_frame_datasets_shape_and_dtype(h5):
    n = h5["particles/mass"].shape[0]
    assert n == 155
    for g in _frames(h5):
        assert set(g.keys()) == set(FRAME_FIELDS)
        for name in FRAME_FIELDS:
            d = g[name]
            assert d.shape == ((n, 3) if name in VEC_FIELDS else (n,)), (g.name, name, d.shape)
            if name in FLOAT_FIELDS:
                assert d.dtype == np.float32, (g.name, name, d.dtype)
                assert np.all(np.isfinite(d[()])), (g.name, name)
            else:
                assert d.dtype == INT_FIELDS[name], (g.name, name, d.dtype)
        phase = g["phase"][()]
        assert set(np.unique(phase)) <= {0, 1, 2, 3}
        body = g["body_id"][()]
        assert np.all(body[phase == 0] == -1)
        assert set(np.unique(g["object_id"][()])) == {0, 1}


def test_boundary_group(h5):
    pos = h5["boundary/position"]
    phase = h5["boundary/phase"]
    assert pos.ndim == 2 and pos.shape[1] == 3 and pos.shape[0] > 0
    assert pos.dtype == np.float32
    assert phase.shape == (pos.shape[0],) and phase.dtype == np.int8
    assert np.all(phase[()] == 3)
    # wall particles lie outside the inside of the container
    x = pos[()]
    lo, hi = h5.attrs["container_min"], h5.attrs["container_max"]
    assert not np.any(np.all((x > lo) & (x < hi), axis=1))
    # stored once: no frame repeats them
    assert all(g["position"].shape[0] == h5["particles/mass"].shape[0] for g in _frames(h5))


def test_particles_group(h5):
    mass = h5["particles/mass"][()]
    material = h5["particles/material"]
    n = mass.shape[0]
    assert mass.shape == (n,) and mass.dtype.kind == "f" and np.all(mass > 0)
    assert material.shape == (n,) and material.dtype == np.int32
    material = material[()]
    assert set(np.unique(material)) == {0, 1}
    # one mass per material, in the ratio of the rest densities (mass = rho0 * v0)
    m_water, m_oil = np.unique(mass[material == 0]), np.unique(mass[material == 1])
    assert len(m_water) == 1 and len(m_oil) == 1
    assert m_oil[0] / m_water[0] == pytest.approx(0.8, rel=1e-12)
    obj = h5["frames/000000/object_id"][()]
    for oid, mid, *_ in OBJECTS:
        assert np.all(material[obj == oid] == mid)


def test_particles_keep_their_identity(h5):
    frames = _frames(h5)
    first = {name: frames[0][name][()] for name in ("object_id", "phase", "body_id")}
    prev = frames[0]["position"][()]
    for g in frames[1:]:
        for name, ref in first.items():
            np.testing.assert_array_equal(g[name][()], ref, err_msg=f"{g.name}/{name}")
        x = g["position"][()]
        # the same index is the same particle: it moved much less than a spacing per frame
        # (a reordering would jump by a good part of the container)
        assert np.abs(x - prev).max() < 0.5 * SPACING, g.name
        prev = x


def _sites(a, b, s):
    """Lattice coordinates (i + 1/2) s in [a, b] for a, b on multiples of s."""
    return (np.arange(round(a / s), round(b / s)) + 0.5) * s


def test_initial_frame_is_the_lattice(h5):
    g = h5["frames/000000"]
    pos, vel = g["position"][()], g["velocity"][()]
    temp, obj = g["temperature"][()], g["object_id"][()]
    for oid, _, lo, hi, v, t in OBJECTS:
        axes = [_sites(lo[k], hi[k], SPACING) for k in range(3)]
        want = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        got = pos[obj == oid]
        assert got.shape == want.shape, (oid, got.shape, want.shape)
        got = got[np.lexsort(got.T[::-1])]
        want = want[np.lexsort(want.T[::-1])]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-7)
        np.testing.assert_array_equal(vel[obj == oid], np.float32(v)[None, :].repeat(len(got), 0))
        np.testing.assert_array_equal(temp[obj == oid], np.float32(t))
    assert np.all(g["phase"][()] == 0) and np.all(g["body_id"][()] == -1)


def test_info_summary(run):
    _, out, _ = run
    d = info(out)
    assert d["frames"] == N_FRAMES
    assert d["particles"] == 155
    assert d["time"] == pytest.approx(DURATION, abs=1e-9)
    assert d["scene"] == "two_boxes"
    assert d["particle_spacing"] == SPACING
    assert d["complete"] is True
    assert d["sphpipe_version"] == sphpipe.__version__


def _all_items(f):
    """Every dataset (path -> array) and attribute ((path, name) -> value) in a file."""
    data, attrs = {}, {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            data[name] = obj[()]
        for k, v in obj.attrs.items():
            attrs[(name, k)] = v

    f.visititems(visit)
    for k, v in f.attrs.items():
        attrs[("/", k)] = v
    return data, attrs


def test_same_scene_twice_gives_identical_frames(run, tmp_path):
    _, out_b, result_b = _run(tmp_path / "run_b")
    assert result_b.error is None
    with h5py.File(run[1], "r") as fa, h5py.File(out_b, "r") as fb:
        da, aa = _all_items(fa)
        db, ab = _all_items(fb)
    assert sorted(da) == sorted(db)
    assert sum(1 for k in da if k.startswith("frames/")) == N_FRAMES * len(FRAME_FIELDS)
    for key in da:
        assert da[key].dtype == db[key].dtype, key
        assert np.array_equal(da[key], db[key]), f"{key} differs between two identical runs"
    assert sorted(aa) == sorted(ab)
    for key in aa:
        if key == ("/", "scene_file"):  # the two scene files live in different folders
            continue
        if key[1] == "wall_seconds":  # the seconds a frame took: a clock, not a result
            continue
        assert np.array_equal(aa[key], ab[key]), key


def test_docs_name_every_attribute_and_dataset(h5):
    """docs/frames.md names (in backticks) every group, dataset and attribute the writer makes."""
    text = DOC.read_text(encoding="utf-8")
    names = set(h5.attrs)
    names |= set(h5.keys())
    for group in ("boundary", "particles"):
        names |= set(h5[group].keys())
    g = h5["frames/000000"]
    names |= set(g.keys()) | set(g.attrs)
    missing = sorted(n for n in names if f"`{n}`" not in text)
    assert not missing, f"docs/frames.md does not document {missing}"
    assert "float32" in text and "`complete`" in text


def test_scene_text_is_verbatim_with_crlf_line_ends(tmp_path):
    from sphpipe.io.frames import FrameWriter
    from sphpipe.sim.model import build

    scene = tmp_path / "crlf.toml"
    scene.write_bytes(SCENE.replace("\n", "\r\n").encode("utf-8"))
    loaded = load_scene(scene, overrides=OVERRIDES)
    model, state, bx = build(loaded)
    out = tmp_path / "crlf.h5"
    with FrameWriter(out, loaded, model, state.in_output_order("mass"),
                     state.in_output_order("material"), bx):
        pass
    with h5py.File(out, "r") as f:
        assert f.attrs["scene"] == scene.read_bytes().decode("utf-8")
