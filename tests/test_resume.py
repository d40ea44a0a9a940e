"""Runs that survive (issue 18): a real ``sphpipe simulate`` killed mid-run (SIGKILL) or
stopped (SIGTERM, SIGINT) and resumed from its checkpoint gives the frames an
uninterrupted run gives, bit for bit; ``sphpipe run`` goes on with a half-done
simulation; frames do not depend on the Numba thread count.

The scene has every effect at once (1,888 particles): warm water, a cold elastic cube
that softens and melts in it (heat diffusion, phase change, bonds removed), a rigid
ball that sinks, and a heated floor. Each run takes a few seconds on one thread.
Every command runs as ``python -m sphpipe.cli ...`` in a child process.
"""

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

SCENE = """\
name = "mixed"

[simulation]
duration = 0.4
fps = 30
particle_spacing = 0.015
checkpoint_every = 2

[container]
min = [0.0, 0.0, 0.0]
max = [0.3, 0.25, 0.4]

[materials.water]
rest_density = 1000.0
gas_constant = 200.0
viscosity = 1.0
diffusivity = 2e-3

[materials.jelly]
rest_density = 1000.0
gas_constant = 200.0
phase = "elastic"
youngs_modulus = 2e4
damping = 20.0
melting_point = 300.0
solidification_point = 290.0
diffusivity = 2e-3

[materials.steel]
rest_density = 3000.0
gas_constant = 200.0
phase = "rigid"

[[objects]]
name = "pool"
shape = "box"
material = "water"
min = [0.0, 0.0, 0.0]
max = [0.3, 0.25, 0.08]
temperature = 330.0

[[objects]]
name = "cube"
shape = "box"
material = "jelly"
min = [0.04, 0.06, 0.12]
max = [0.14, 0.16, 0.22]
temperature = 285.0

[[objects]]
name = "ball"
shape = "sphere"
material = "steel"
center = [0.22, 0.12, 0.18]
radius = 0.04
velocity = [0.0, 0.0, -0.5]

[[heat_sources]]
name = "floor"
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 0.0]
temperature = 340.0
"""
N_FRAMES = 13  # floor(0.4 * 30) + 1
DFSPH = ["--set", 'simulation.solver="dfsph"']


def _env(threads=1):
    return dict(os.environ, NUMBA_NUM_THREADS=str(threads))


def _cli(args, cwd, threads=1):
    return subprocess.run([sys.executable, "-m", "sphpipe.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600, env=_env(threads))


def _start(args, cwd):
    return subprocess.Popen([sys.executable, "-m", "sphpipe.cli", *map(str, args)], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env())


def _wait_for_checkpoint(proc, ckpt, frame, timeout=300):
    """Poll until the checkpoint of the running ``proc`` says ``frame`` or later (the
    checkpoint is replaced atomically, so a read sees a whole file)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert proc.poll() is None, f"the run ended first: {proc.communicate()}"
        if os.path.exists(ckpt):
            try:
                with h5py.File(ckpt, "r") as f:
                    if int(f.attrs["frame"]) >= frame:
                        return
            except (OSError, KeyError):
                pass
        time.sleep(0.01)
    raise AssertionError("no checkpoint in time")


def _frames(path):
    """{frame name: ({attr: value}, {dataset path: array})} of a whole frame file."""
    out = {}
    with h5py.File(path, "r") as f:
        for name, g in f["frames"].items():
            data = {}
            g.visititems(lambda k, v: data.__setitem__(k, v[()])
                         if isinstance(v, h5py.Dataset) else None)
            out[name] = (dict(g.attrs), data)
    return out


def _assert_same_frames(path, ref):
    got, want = _frames(path), _frames(ref)
    assert sorted(got) == sorted(want) == [f"{k:06d}" for k in range(N_FRAMES)]
    for name in want:
        (ga, gd), (wa, wd) = got[name], want[name]
        assert sorted(ga) == sorted(wa) and sorted(gd) == sorted(wd), name
        for k in wa:
            if k == "wall_seconds":  # the seconds the frame took: a clock, not a result
                continue
            assert np.array_equal(ga[k], wa[k]), (name, k, ga[k], wa[k])
        for k in wd:
            assert np.array_equal(gd[k], wd[k]), (name, k)  # bit for bit


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("resume")
    (d / "mixed.toml").write_text(SCENE, encoding="utf-8")
    return d


@pytest.fixture(scope="module")
def warm(work):
    """One throwaway run of each solver first, so that every later run loads the same
    cached Numba code: code compiled in the process that runs it can differ from the
    cached code in the last bit (tests/test_wcsph_regression.py), and a function first
    met mid-run (at the first melt, say) would be compiled in the reference run alone."""
    for solver in ([], DFSPH):
        r = _cli(["simulate", "mixed.toml", "-o", work / "warm.h5", "--no-progress", *solver],
                 work)
        assert r.returncode == 0, r.stderr


@pytest.fixture(scope="module")
def ref_wcsph(work, warm):
    """The uninterrupted run (solver auto: WCSPH, the scene has an elastic material), on
    two Numba threads; every interrupted run below is on one."""
    out = work / "ref_wcsph.h5"
    r = _cli(["simulate", "mixed.toml", "-o", out, "--no-progress"], work, threads=2)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        # the scene does what it says: the cube melts, the ball stays rigid
        first, last = f["frames/000000/phase"][()], f[f"frames/{N_FRAMES - 1:06d}/phase"][()]
        assert np.count_nonzero(last == 1) < np.count_nonzero(first == 1) / 2
        assert np.count_nonzero(last == 2) == np.count_nonzero(first == 2) > 0
    assert not os.path.exists(f"{out}.ckpt"), "a complete run leaves no checkpoint"
    return out


@pytest.fixture(scope="module")
def ref_dfsph(work, warm):
    """DFSPH's uninterrupted run, on one thread."""
    out = work / "ref_dfsph.h5"
    r = _cli(["simulate", "mixed.toml", "-o", out, "--no-progress", *DFSPH], work)
    assert r.returncode == 0, r.stderr
    return out


def test_thread_count_does_not_change_the_frames(work, ref_wcsph, ref_dfsph):
    """NUMBA_NUM_THREADS=1 and =2 of the same mixed scene (liquid, elastic, rigid, heat,
    phase change), on either solver: identical frames, every dataset and attribute."""
    out = work / "one_thread.h5"
    r = _cli(["simulate", "mixed.toml", "-o", out, "--no-progress"], work, threads=1)
    assert r.returncode == 0, r.stderr
    _assert_same_frames(out, ref_wcsph)
    out = work / "two_threads_dfsph.h5"
    r = _cli(["simulate", "mixed.toml", "-o", out, "--no-progress", *DFSPH], work, threads=2)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        assert f["frames/000001"].attrs["solver"] == "dfsph"
    _assert_same_frames(out, ref_dfsph)


def test_sigkill_then_resume_gives_the_same_frames(work, ref_wcsph):
    out = work / "killed.h5"
    p = _start(["simulate", "mixed.toml", "-o", out, "--no-progress"], work)
    _wait_for_checkpoint(p, f"{out}.ckpt", 5)  # written after frame 4 (every 2 frames)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    assert p.returncode == -signal.SIGKILL
    # every finished frame is readable after the kill
    with h5py.File(out, "r") as f:
        assert bool(f.attrs["complete"]) is False
        names = sorted(f["frames"], key=int)
        assert 5 <= len(names) < N_FRAMES and names == [f"{k:06d}" for k in range(len(names))]
        for name in names:
            assert f["frames"][name]["position"][()].shape == (1888, 3)
    r = _cli(["simulate", "--resume", out, "--no-progress"], work)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"wrote frames 5..{N_FRAMES - 1} (resumed)"), r.stdout
    _assert_same_frames(out, ref_wcsph)
    assert not os.path.exists(f"{out}.ckpt")
    with h5py.File(out, "r") as f:
        assert bool(f.attrs["complete"]) is True


def test_sigterm_checkpoints_exits_143_with_one_line_and_resumes(work, ref_dfsph):
    """DFSPH carries warm-start pressures from step to step: the checkpoint has them."""
    out = work / "stopped.h5"
    p = _start(["simulate", "mixed.toml", "-o", out, "--no-progress", *DFSPH], work)
    _wait_for_checkpoint(p, f"{out}.ckpt", 3)
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 128 + signal.SIGTERM, (p.returncode, stderr)
    lines = stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, lines
    assert lines[0].startswith("error: stopped by SIGTERM at t = "), lines[0]
    assert lines[0].endswith(f"resume with: sphpipe simulate --resume {out}"), lines[0]
    assert stdout == ""
    with h5py.File(f"{out}.ckpt", "r") as f:
        stopped_at = int(f.attrs["frame"])
        assert 3 <= stopped_at < N_FRAMES
        assert bool(f.attrs["mid_frame"]) is True  # the step it was in, not the frame
    assert os.path.exists(work / "stopped.xdmf"), "ParaView can open the partial run"
    # the scene may be given again: it must be the run's own
    r = _cli(["simulate", "mixed.toml", "--resume", out, "--no-progress", *DFSPH], work)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"wrote frames {stopped_at}..{N_FRAMES - 1} (resumed)")
    _assert_same_frames(out, ref_dfsph)


def test_run_resumes_a_half_done_simulation(work, ref_wcsph):
    """Ctrl-C (SIGINT) during `run`'s simulation: exit 130 and one line; the same
    command again goes on from the checkpoint, and its frames are the uninterrupted
    run's."""
    folder = work / "pipeline"
    p = _start(["run", "mixed.toml", "-o", folder, "--no-progress"], work)
    _wait_for_checkpoint(p, folder / "mixed.h5.ckpt", 3)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, (p.returncode, stderr)
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: stopped by SIGINT during the "
                                                   "simulation"), lines
    assert "run the same command again" in lines[0]
    with h5py.File(folder / "mixed.h5.ckpt", "r") as f:
        stopped_at = int(f.attrs["frame"])
    r = _cli(["run", "mixed.toml", "-o", folder, "--no-progress"], work)
    assert r.returncode == 0, r.stderr
    first = r.stdout.splitlines()[0]
    assert first.startswith(f"simulate    frames {stopped_at}..{N_FRAMES - 1} resumed"), first
    _assert_same_frames(folder / "mixed.h5", ref_wcsph)
    assert len(list((folder / "png").glob("*.png"))) == N_FRAMES


def test_resume_refuses_another_scene_and_a_missing_checkpoint(work, ref_wcsph):
    r = _cli(["simulate", "--resume", ref_wcsph, "--no-progress"], work)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert "no checkpoint" in r.stderr and "Traceback" not in r.stderr
    out = work / "other.h5"
    p = _start(["simulate", "mixed.toml", "-o", out, "--no-progress"], work)
    _wait_for_checkpoint(p, f"{out}.ckpt", 3)
    p.send_signal(signal.SIGTERM)
    p.communicate(timeout=120)
    r = _cli(["simulate", "mixed.toml", "--resume", out, "--set", "simulation.fps=20"], work)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert "another scene text, scale or --set" in r.stderr
