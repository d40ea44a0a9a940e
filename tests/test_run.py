"""Runs through the real command line: the good run, the blow-up, and `sphpipe info`.

Every case runs ``python -m sphpipe.cli ...`` in a child process (stderr is a pipe, not
a terminal). The scene is a 0.1 m cube of water (125 particles) collapsing in a 0.2 m
open tank; each run takes about a second once Numba's cache is warm.

The blow-up is made deterministic with ``simulation.dt_min``: the time step is
``cfl * spacing / (sqrt(k) + max|v|)`` (docs/scene.md, ``simulation.cfl``), so with
dt_min = cfl * spacing / (sqrt(k) + 0.5) the run stops as soon as the collapsing
water moves faster than 0.5 m/s, a few frames in (frame 5 today). dt_min only
decides when to stop, never the step itself, so every frame before the stop must be
bit-identical to the same frame of a run without it.
"""

import math
import os
import re
import subprocess
import sys

import h5py
import numpy as np
import pytest

from sphpipe.io.frames import FRAME_FIELDS

SCENE = """\
name = "tiny"

[simulation]
duration = 0.1
fps = 100
particle_spacing = 0.02
solver = "wcsph"   # the blow-up below is made by dt_min on WCSPH's step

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
N_PARTICLES = 125
N_FRAMES = 11  # floor(0.1 * 100) + 1
CFL, SPACING, SOUND = 0.4, 0.02, math.sqrt(100.0)
DT_MIN = CFL * SPACING / (SOUND + 0.5)  # a step this short means max|v| > 0.5 m/s
BLOW_UP = ["--set", f"simulation.dt_min={DT_MIN!r}", "--set", "simulation.duration=0.3",
           "--set", 'simulation.solver="wcsph"']


def _cli(args, cwd):
    return subprocess.run([sys.executable, "-m", "sphpipe.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300, env=dict(os.environ))


def _info(path, cwd):
    r = _cli(["info", path], cwd)
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    fields = {}
    for line in r.stdout.splitlines():
        key, _, value = line.partition(":")
        fields[key.strip()] = value.strip()
    return fields


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli_run")
    (d / "tiny.toml").write_text(SCENE, encoding="utf-8")
    return d


@pytest.fixture(scope="module")
def good(work):
    """A complete run, written into a folder that does not exist yet."""
    out = work / "not" / "there" / "yet" / "tiny.h5"
    assert not out.parent.exists()
    r = _cli(["simulate", "tiny.toml", "-o", out, "--no-progress"], work)
    return out, r


@pytest.fixture(scope="module")
def blown(work):
    out = work / "blown" / "tiny.h5"
    r = _cli(["simulate", "tiny.toml", "-o", out, "--no-progress", *BLOW_UP], work)
    return out, r


def test_good_run_exit_code_and_output(good):
    out, r = good
    assert r.returncode == 0, r.stderr
    assert out.is_file(), "the missing output folders are created"
    # --no-progress: nothing on stderr
    assert r.stderr == ""
    lines = r.stdout.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"wrote {N_FRAMES} frames of {N_PARTICLES} particles"), lines[0]
    assert "0.100 s simulated" in lines[0] and str(out) in lines[0]


def test_good_run_file_is_complete(good):
    out, _ = good
    with h5py.File(out, "r") as f:
        assert bool(f.attrs["complete"]) is True
        assert sorted(f["frames"]) == [f"{k:06d}" for k in range(N_FRAMES)]


def test_info_on_a_good_file_matches_the_file(good, work):
    out, _ = good
    d = _info(out, work)
    with h5py.File(out, "r") as f:
        names = sorted(f["frames"])
        n = f["particles/mass"].shape[0]
        nb = f["boundary/position"].shape[0]
        t_last = float(f["frames"][names[-1]].attrs["time"])
        scene_name = f.attrs["scene_name"]
    assert d["file"] == str(out)
    assert d["scene"] == scene_name == "tiny"
    assert int(d["frames"]) == len(names) == N_FRAMES
    assert d["particles"] == f"{n} (+ {nb} wall particles)" and n == N_PARTICLES
    assert d["time"] == f"{t_last:.4f} s simulated" and abs(t_last - 0.1) < 1e-9
    assert d["spacing"] == "0.02 m"
    assert d["complete"] == "yes"


def test_progress_without_a_terminal_is_a_plain_line_per_interval(work, tmp_path):
    """stderr is a pipe here: no bar, but plain lines (frame k/n, simulated time, steps/s,
    elapsed and time left); with SPHPIPE_PROGRESS_INTERVAL=0 one per frame, the first
    after frame 0. --progress asks for the bar itself."""
    out = tmp_path / "p.h5"
    env = dict(os.environ, SPHPIPE_PROGRESS_INTERVAL="0")
    r = subprocess.run([sys.executable, "-m", "sphpipe.cli", "simulate", "tiny.toml", "-o",
                        str(out), "--set", "simulation.duration=0.02"], cwd=work,
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    assert [re.match(r"tiny: frame (\d+)/3 t=", ln).group(1) for ln in lines] == ["1", "2", "3"], lines
    assert all("steps/s" in ln and "elapsed" in ln for ln in lines), lines
    assert "left)" in lines[1], lines  # an estimate once one frame has been timed
    assert len(r.stdout.splitlines()) == 1
    r = _cli(["simulate", "tiny.toml", "-o", tmp_path / "b.h5", "--progress",
              "--set", "simulation.duration=0.02"], work)
    assert r.returncode == 0, r.stderr
    assert "100%|" in r.stderr and "3/3" in r.stderr, r.stderr  # the tqdm bar


def _failure(r):
    """Frame and step named by the one stderr line of a blow-up."""
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout, r.stderr
    assert r.returncode == 3, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].strip(), f"expected one line on stderr, got {lines!r}"
    m = re.search(r"frame (\d+) at step (\d+)", lines[0])
    assert m, lines[0]
    return lines[0], int(m.group(1)), int(m.group(2))


def test_blow_up_exits_3_with_one_line(blown):
    out, r = blown
    line, frame, step = _failure(r)
    assert line.startswith("error: blow-up")
    assert "dt_min" in line, line
    assert str(out) in line and f"frames 0..{frame - 1}" in line, line
    assert frame >= 2, "the scene should fail a few frames in, so that frames are kept"
    assert r.stdout == "", "no summary line for a failed run"


def test_blow_up_keeps_every_finished_frame(blown, good):
    out, r = blown
    _, frame, step = _failure(r)
    with h5py.File(out, "r") as f:
        assert bool(f.attrs["complete"]) is False
        names = sorted(f["frames"])
        assert names == [f"{k:06d}" for k in range(frame)]
        for k, name in enumerate(names):
            g = f["frames"][name]
            assert set(g.keys()) == set(FRAME_FIELDS)
            assert abs(g.attrs["time"] - k / 100.0) <= 1e-9
            assert g.attrs["step"] < step
            assert g["position"].shape == (N_PARTICLES, 3)
        # the kept frames are the frames of the good run (dt_min never changes a step)
        ref_out, ref = good
        assert ref.returncode == 0
        assert frame <= N_FRAMES, "the reference run is too short to compare"
        with h5py.File(ref_out, "r") as fr:
            for name in names:
                for field in FRAME_FIELDS:
                    a, b = f["frames"][name][field][()], fr["frames"][name][field][()]
                    assert np.array_equal(a, b), (name, field)
                assert f["frames"][name].attrs["step"] == fr["frames"][name].attrs["step"]
            assert np.array_equal(f["boundary/position"][()], fr["boundary/position"][()])
            assert np.array_equal(f["particles/mass"][()], fr["particles/mass"][()])


def test_info_on_a_blown_up_file(blown, work):
    out, r = blown
    _, frame, _ = _failure(r)
    d = _info(out, work)
    assert d["complete"].startswith("no"), d["complete"]
    assert int(d["frames"]) == frame
    assert d["time"] == f"{(frame - 1) / 100.0:.4f} s simulated"
    assert d["scene"] == "tiny"
