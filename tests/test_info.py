"""`sphpipe info` (io/summary.py through io/frames.info, cli_info.py): what a run did,
from its frame file.

Two files: one written with FrameWriter with chosen phases, positions and solver figures
(16 particles, 4 frames), so that every count, bound and figure, and the whole text, are
known exactly; and a real run of test_resume's mixed scene (water, a melting jelly cube,
a steel ball; DFSPH, 0.2 s), whose summary must equal what h5py and numpy read from it,
also once the attributes that older files lack are deleted.
"""

import json
import re
import shutil
from collections import Counter
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from sphpipe.cli_info import info as info_command
from sphpipe.io.frames import FrameWriter, info
from sphpipe.phases import Phase
from sphpipe.scene import load_scene
from sphpipe.sim.model import build
from sphpipe.sim.run import simulate
from test_resume import DFSPH, SCENE as MIXED

DOC = Path(__file__).resolve().parent.parent / "docs" / "frames.md"

SCENE = """\
name = "melt_pool"

[simulation]
duration = 0.3
fps = 10
particle_spacing = 0.05

[container]
min = [0.0, 0.0, 0.0]
max = [0.3, 0.3, 0.3]

[materials.water]
rest_density = 1000.0
gas_constant = 100.0

[materials.jelly]
rest_density = 1000.0
gas_constant = 100.0
phase = "elastic"
youngs_modulus = 2e4

[[objects]]
name = "pool"
shape = "box"
material = "water"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.1]

[[objects]]
name = "cube"
shape = "box"
material = "jelly"
min = [0.15, 0.15, 0.15]
max = [0.25, 0.25, 0.25]
"""
L, E, R, B, W = (int(p) for p in Phase)
# the phases of the 16 particles (8 of water, then 8 of jelly) in the 4 frames
PHASES = [[L] * 6 + [W] * 2 + [E] * 8,
          [L] * 8 + [E] * 5 + [L] * 3,
          [L] * 8 + [E] * 2 + [L] * 6,
          [L] * 7 + [B] + [L] * 8]
# per frame: steps_in_frame, step_bound, density iterations (mean, max), density error
# (mean, max), wall_seconds; frame k is at 0.1 k s
STATS = [(0, "", 0.0, 0, 0.0, 0.0, 0.25),
         (10, "flow", 2.0, 5, 1e-4, 1e-3, 0.5),
         (20, "tension", 3.0, 9, 2e-4, 5e-3, 0.75),
         (30, "flow", 4.0, 7, 3e-4, 2e-3, 1.5)]
FIRST_MIN, FIRST_MAX = (0.05, 0.06, 0.07), (0.25, 0.26, 0.27)
LAST_MIN, LAST_MAX = (0.01, 0.02, 0.03), (0.29, 0.28, 0.27)
FRAME_STATS_ATTRS = ("solver", "steps_in_frame", "dt_mean", "step_bound",
                     "density_iterations", "divergence_iterations", "viscosity_iterations",
                     "elastic_iterations", "density_iterations_max", "density_error_mean",
                     "density_error_max", "wall_seconds")


def _positions(k, n):
    rng = np.random.default_rng(k)
    x = rng.uniform(0.1, 0.2, (n, 3))
    lo, hi = (FIRST_MIN, FIRST_MAX) if k == 0 else (LAST_MIN, LAST_MAX)
    x[0], x[9] = lo, hi
    x[np.asarray(PHASES[k]) == W] = 5.0  # outside the container: not in the bounds
    return x


@pytest.fixture(scope="module")
def known(tmp_path_factory):
    """A frame file with the phases, positions and figures above."""
    d = tmp_path_factory.mktemp("info_known")
    scene = d / "melt_pool.toml"
    scene.write_text(SCENE, encoding="utf-8")
    loaded = load_scene(scene)
    model, state, bx = build(loaded)
    material = state.in_output_order("material")
    assert material.tolist() == [0] * 8 + [1] * 8
    n = len(material)
    out = d / "known.h5"
    with FrameWriter(out, loaded, model, state.in_output_order("mass"), material, bx) as w:
        step = 0
        for k, (steps, bound, it, it_max, err, err_max, wall) in enumerate(STATS):
            step += steps
            data = {"position": _positions(k, n), "velocity": np.zeros((n, 3)),
                    "density": np.full(n, 1000.0), "pressure": np.zeros(n),
                    "temperature": np.full(n, 293.15),
                    "phase": np.asarray(PHASES[k], dtype=np.int8),
                    "object_id": material.astype(np.int32),
                    "body_id": np.full(n, -1, dtype=np.int32), "strain": np.zeros(n)}
            attrs = {"solver": "dfsph", "steps_in_frame": steps,
                     "dt_mean": 0.1 / steps if steps else 0.0, "step_bound": bound,
                     "density_iterations": it, "divergence_iterations": 1.0 if steps else 0.0,
                     "viscosity_iterations": 6.0 if steps else 0.0, "elastic_iterations": 0.0,
                     "density_iterations_max": it_max, "density_error_mean": err,
                     "density_error_max": err_max, "wall_seconds": wall}
            w.write(0.1 * k, step, 0.1 / steps if steps else 0.0, data, attrs)
        w.finish()
    return out, scene, len(bx)


def _cli(*args):
    """`sphpipe info ARGS` in-process: the result's stdout and stderr apart."""
    return CliRunner().invoke(info_command, [str(a) for a in args])


def _counts_from_file(path, name):
    """{material: {phase name: particles}} of frame ``name``, read with h5py."""
    with h5py.File(path, "r") as f:
        names = [str(m) for m in f.attrs["material_names"]]
        mat = f["particles/material"][()]
        phase = f["frames"][name]["phase"][()]
    c = Counter(zip(mat.tolist(), phase.tolist()))
    return {m: {p.name.lower(): c[(i, int(p))] for p in Phase} for i, m in enumerate(names)}


def _bounds_from_file(path, name):
    with h5py.File(path, "r") as f:
        g = f["frames"][name]
        x, phase = g["position"][()], g["phase"][()]
    x = x[phase != W]
    return {"min": [float(v) for v in x.min(axis=0)], "max": [float(v) for v in x.max(axis=0)]}


def test_known_file_counts_bounds_and_figures(known):
    path, scene, nb = known
    d = info(path)
    assert d["materials"] == ["water", "jelly"]
    zero = dict.fromkeys(["liquid", "elastic", "rigid", "boundary", "waiting"], 0)
    assert d["first"]["counts"] == {"water": {**zero, "liquid": 6, "waiting": 2},
                                    "jelly": {**zero, "elastic": 8}}
    assert d["last"]["counts"] == {"water": {**zero, "liquid": 7, "boundary": 1},
                                   "jelly": {**zero, "liquid": 8}}
    for which, name in (("first", "000000"), ("last", "000003")):
        assert d[which]["counts"] == _counts_from_file(path, name)
        assert d[which]["bounds"] == _bounds_from_file(path, name)
    assert d["first"]["bounds"] == {"min": [float(np.float32(v)) for v in FIRST_MIN],
                                    "max": [float(np.float32(v)) for v in FIRST_MAX]}
    assert (d["first"]["frame"], d["last"]["frame"]) == (0, 3)
    assert d["last"]["time"] == pytest.approx(0.3, abs=1e-12)
    assert d["container"] == {"min": [0.0, 0.0, 0.0], "max": [0.3, 0.3, 0.3]}
    assert (d["particles"], d["boundary_particles"], d["frames"]) == (16, nb, 4)
    assert (d["scene"], d["scene_file"], d["complete"]) == ("melt_pool", str(scene), True)
    s = d["solver"]
    assert s["name"] == "dfsph" and s["steps"] == 60
    assert s["dt_mean"] == pytest.approx(0.3 / 60, rel=1e-12)
    assert s["step_bound"] == {"flow": 2 / 3, "tension": 1 / 3}
    assert list(s["step_bound"]) == ["flow", "tension"]  # the most frames first
    assert s["density_iterations"] == pytest.approx((10 * 2 + 20 * 3 + 30 * 4) / 60, rel=1e-12)
    assert s["divergence_iterations"] == 1.0 and s["viscosity_iterations"] == 6.0
    assert s["elastic_iterations"] == 0.0
    assert s["density_iterations_max"] == 9
    assert s["density_error_mean"] == pytest.approx((10e-4 + 40e-4 + 90e-4) / 60, rel=1e-12)
    assert s["density_error_max"] == 5e-3
    assert d["wall_seconds"] == 3.0 and d["wall_seconds_frames"] == 4


def test_known_file_text(known):
    path, scene, nb = known
    r = _cli(path)
    assert r.exit_code == 0 and r.stderr == "", r.output
    assert r.stdout.splitlines() == [
        f"file:       {path}",
        "scene:      melt_pool",
        f"scene file: {scene}",
        "frames:     4",
        "time:       0.3000 s simulated",
        "wall time:  3.00 s computing",
        "complete:   yes",
        f"particles:  16 (+ {nb} wall particles)",
        "spacing:    0.05 m",
        "materials:  first frame (0.0000 s)   last frame (0.3000 s)",
        "  water     6 liquid, 2 waiting      7 liquid, 1 boundary",
        "  jelly     8 elastic                8 liquid",
        "bounds:     first frame (0.05, 0.06, 0.07) to (0.25, 0.26, 0.27) m",
        "            last frame  (0.01, 0.02, 0.03) to (0.29, 0.28, 0.27) m",
        "container:  (0, 0, 0) to (0.3, 0.3, 0.3) m",
        "solver:     dfsph, 60 steps, mean dt 5.00e-03 s",
        "            step bound by flow 67%, tension 33% (of the frames)",
        "            iterations per step: density 3.3 (max 9), divergence 1.0, viscosity 6.0",
        "            density error: mean 0.0233%, max 0.5%",
    ]


def test_json_is_the_library_dict(known):
    path, _, _ = known
    r = _cli(path, "--json")
    assert r.exit_code == 0 and r.stderr == "", r.output
    assert r.stdout.count("\n") == 1  # one object on one line
    assert json.loads(r.stdout) == info(path)


def test_docs_name_every_key(known):
    """docs/frames.md's paragraph on `sphpipe info` names every key of the summary."""
    text = DOC.read_text(encoding="utf-8")
    para = re.search(r"^`sphpipe info OUT.h5` prints.*?\n\n", text, re.S | re.M).group(0)
    d = info(known[0])
    assert d["phases"] == ["liquid", "elastic", "rigid", "boundary", "waiting"]
    assert [int(p) for p in Phase] == [0, 1, 2, 3, 4]
    keys = set(d) | set(d["first"]) | set(d["first"]["bounds"]) | set(d["solver"])
    keys |= set(d["container"]) | set(d["phases"])
    missing = sorted(k for k in keys if f"`{k}`" not in para)
    assert not missing, f"docs/frames.md's info paragraph does not name {missing}"


def test_a_frame_without_phase_is_one_line(known, tmp_path):
    bad = tmp_path / "bad.h5"
    shutil.copy(known[0], bad)
    with h5py.File(bad, "r+") as f:
        del f["frames/000003/phase"]
    r = _cli(bad)
    assert r.exit_code == 2 and r.stdout == ""
    assert r.stderr == f"error: {bad}: damaged frame file: frame 3 has no dataset phase\n"


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    """A real DFSPH run of the mixed scene for 0.2 s (7 frames)."""
    d = tmp_path_factory.mktemp("info_mixed")
    scene = d / "mixed.toml"
    scene.write_text(MIXED, encoding="utf-8")
    loaded = load_scene(scene, overrides=(DFSPH[1], "simulation.duration=0.2"))
    out = d / "mixed.h5"
    result = simulate(loaded, out)
    assert result.error is None and result.frames == 7
    return out


def test_real_run_summary_equals_the_file(mixed):
    d = info(mixed)
    with h5py.File(mixed, "r") as f:
        names = sorted(f["frames"])
        attrs = [dict(f["frames"][n].attrs) for n in names]
        n, nb = f["particles/mass"].shape[0], f["boundary/position"].shape[0]
    assert (d["frames"], d["particles"], d["boundary_particles"]) == (7, n, nb) == (7, 1888, nb)
    assert d["materials"] == ["water", "jelly", "steel"]
    for which, name in (("first", names[0]), ("last", names[-1])):
        assert d[which]["counts"] == _counts_from_file(mixed, name)
        assert d[which]["bounds"] == _bounds_from_file(mixed, name)
    first = d["first"]["counts"]
    assert (first["water"]["liquid"], first["jelly"]["elastic"], first["steel"]["rigid"]) \
        == (1600, 216, 72)
    s = d["solver"]
    steps = [int(a["steps_in_frame"]) for a in attrs]
    assert s["steps"] == sum(steps) == int(attrs[-1]["step"]) > 0
    assert s["name"] == "dfsph"
    assert s["dt_mean"] == pytest.approx(float(attrs[-1]["time"]) / sum(steps), rel=1e-9)
    bounds = Counter(str(a["step_bound"]) for a in attrs[1:])
    assert s["step_bound"] == {b: c / 6 for b, c in bounds.items()}
    assert s["density_error_max"] == max(float(a["density_error_max"]) for a in attrs)
    assert s["density_iterations_max"] == max(int(a["density_iterations_max"]) for a in attrs)
    walls = [float(a["wall_seconds"]) for a in attrs]
    assert all(w > 0 for w in walls)
    assert d["wall_seconds"] == sum(walls) and d["wall_seconds_frames"] == 7
    r = _cli(mixed, "--json")
    assert r.exit_code == 0 and json.loads(r.stdout) == d


def test_a_file_without_the_newer_attributes_still_summarises(mixed, tmp_path):
    old = tmp_path / "old.h5"
    shutil.copy(mixed, old)
    with h5py.File(old, "r+") as f:
        for g in f["frames"].values():
            for key in FRAME_STATS_ATTRS:
                del g.attrs[key]
        last_step = int(f["frames"][sorted(f["frames"])[-1]].attrs["step"])
    d, new = info(old), info(mixed)
    s = d["solver"]
    assert s["name"] is None and s["steps"] == last_step == new["solver"]["steps"]
    assert s["dt_mean"] == pytest.approx(0.2 / last_step, rel=1e-9)
    assert s["step_bound"] == {}
    assert all(s[k] is None for k in FRAME_STATS_ATTRS[4:-1])
    assert d["wall_seconds"] is None and d["wall_seconds_frames"] == 0
    assert d["first"] == new["first"] and d["last"] == new["last"]
    r = _cli(old)
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert "wall time:  not recorded" in lines
    assert f"solver:     not recorded, {last_step} steps, mean dt {0.2 / last_step:.2e} s" \
        in lines
    assert lines[-1].startswith("solver:")  # nothing more about the solver
