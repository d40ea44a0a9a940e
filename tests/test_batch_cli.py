"""`sphpipe batch` from the command line on its own local cluster (one worker): what it
prints (the dashboard, the progress, a line per run with its outcome, the index), and
that a second run says it has nothing to do. The scene is tests/golden_cases.py SCENE
(152 particles, 5 frames)."""

import json
import os
import subprocess
import sys

import pytest

import golden_cases as g

pytest.importorskip("pyvista")


def _batch(cwd, *extra):
    env = dict(os.environ, SPHPIPE_PROGRESS_INTERVAL="0")
    return subprocess.run([sys.executable, "-m", "sphpipe.cli", "batch", "warm_cold.toml",
                           "-o", "out", "--workers", "1", "--threads", "1", *extra], cwd=cwd,
                          capture_output=True, text=True, timeout=300, env=env)


def test_batch_prints_the_dashboard_progress_outcomes_and_index(tmp_path):
    (tmp_path / "warm_cold.toml").write_text(g.SCENE)
    r = _batch(tmp_path)
    assert r.returncode == 0, r.stderr
    err = r.stderr.splitlines()
    assert err[0].startswith("Dask dashboard: http://127.0.0.1:") and err[0].endswith("/status")
    # progress without a terminal: plain lines over every task (1 + 5 + 5 + 1)
    assert "batch: task 12/12" in r.stderr and "Traceback" not in r.stderr
    with open(tmp_path / "out" / "batch.json") as fh:
        rec = json.load(fh)["points"][0]
    o = rec["outcome"]
    assert rec["name"] == "warm_cold" and rec["status"] == "done"
    assert r.stdout.splitlines() == [
        f"{'warm_cold':<32s} done  0 bodies, solid 0%, max speed {o['max_speed']:.3g} m/s",
        "index: out/batch.json"]
    assert sorted(os.listdir(tmp_path / "out" / "warm_cold" / "png")) == [
        f"frame_{k:06d}.png" for k in range(g.SCENE_FRAMES)] + ["movie.mp4", "render.json"]
    again = _batch(tmp_path)
    assert again.returncode == 0, again.stderr
    assert "nothing to do: every run is up to date" in again.stdout
    assert "Dask dashboard" not in again.stderr  # no cluster was started
