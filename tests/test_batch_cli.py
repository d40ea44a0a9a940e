"""`sphpipe batch` from the command line on its own local cluster (one worker): what it
prints (the dashboard, the progress, a line per run with its outcome, the index), and
that a second run says it has nothing to do. The scene is tests/golden_cases.py SCENE
(152 particles, 5 frames)."""

import json
import os
import re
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
    # progress without a terminal: plain lines over every task (1 + 5 + 5 + 1), in words
    assert "Traceback" not in r.stderr
    lines = [re.sub(r" \(\d+:\d\d elapsed(, \d+:\d\d left)?\)$", "", ln) for ln in err[1:]]
    for line in ("batch: task 1/12 run 1/1 (warm_cold): simulating, 5/5 frames written; "
                 "1 running",
                 "batch: task 6/12 run 1/1 (warm_cold): reconstructing, 5/5 surfaces done; "
                 "1 running",
                 "batch: task 11/12 run 1/1 (warm_cold): rendering, 5/5 images done; 1 running"):
        assert line in lines, (line, lines)
    assert lines[-1] == "batch: task 12/12 1 done"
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


def test_ctrl_c_stops_a_sweep_in_one_line_and_the_same_command_finishes_it(tmp_path):
    """SIGINT in the middle of a sweep: exit 130 with one line, the local cluster's workers
    gone; the same command again finishes the sweep, and across both runs every output
    was produced once (the journal)."""
    import signal
    import time

    (tmp_path / "warm_cold.toml").write_text(g.SCENE)
    args = [sys.executable, "-m", "sphpipe.cli", "sweep", "warm_cold.toml", "-o", "out",
            "--grid", "materials.water.gas_constant=100,200", "--no-progress"]
    # the command starts with SIGINT ignored, as a job started in the background by a
    # non-interactive shell does (and as it did under a pytest-xdist worker whose earlier
    # tests left SIGINT ignored: the sweep then ran to its end and exited 0); the batch
    # installs its own handler, so the signal still stops it
    proc = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    log = tmp_path / "out" / "batch.log"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if log.exists() and len(log.read_text().splitlines()) >= 3:
            break  # both simulations and a surface are done
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, (proc.returncode, out, err)
    lines = [ln for ln in err.splitlines() if not ln.startswith("Dask dashboard:")]
    assert lines == ["error: interrupted; finished outputs are kept in out: run the same "
                     "command again to go on"]
    assert _left_in(tmp_path) == [], "worker processes outlived the command"
    again = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    outputs = [json.loads(ln)["output"] for ln in log.read_text().splitlines()]
    # per point: frames, movie, and a mesh in each --format (its default) and a PNG per frame
    from sphpipe.cli_batch import sweep

    formats = next(p.default for p in sweep.params if p.name == "fmt").split(",")
    assert len(outputs) == len(set(outputs)) == 2 * (2 + (len(formats) + 1) * g.SCENE_FRAMES)


def _left_in(folder, grace=10.0):
    """Processes still running in ``folder`` (a worker inherits the command's folder),
    after up to ``grace`` seconds for them to end."""
    import time

    import psutil

    def running():
        found = []
        for p in psutil.process_iter(["pid", "cwd"]):
            try:
                if p.info["cwd"] == str(folder) and p.pid != os.getpid():
                    found.append(p.pid)
            except (psutil.Error, OSError):
                continue
        return found

    deadline = time.monotonic() + grace
    while running() and time.monotonic() < deadline:
        time.sleep(0.2)
    return running()


def test_the_ctrl_c_race_report_is_dropped_and_nothing_else():
    """A full `make test` once showed tornado's traceback for distributed's ``sync``
    cancel callback after the interrupt's one line; open_client's filter drops that
    record from tornado's logger, and only that one."""
    import logging

    from sphpipe.batch.cluster import _CancelRace, _quiet_cancel_race

    _quiet_cancel_race()
    _quiet_cancel_race()  # once only
    log = logging.getLogger("tornado.application")

    def record(msg):
        return logging.LogRecord(log.name, logging.ERROR, __file__, 1, msg, None, None)

    race = record("Exception in callback functools.partial(<function sync.<locals>.cancel "
                  "at 0x7f9ffaba9a80>)")
    other = record("Exception in callback functools.partial(<function other at 0x1>)")
    assert sum(isinstance(f, _CancelRace) for f in log.filters) == 1
    assert not log.filter(race) and log.filter(other)
