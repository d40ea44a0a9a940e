"""Sweeps on a real Dask LocalCluster (two worker processes on loopback): a 2 x 2 sweep
of a coarse scene, a second run that does nothing, and a worker killed (SIGKILL) in the
middle of a batch that still produces every output exactly once, with the same content
as the undisturbed sweep.

The scene is tests/golden_cases.py SCENE (two small blocks of water, 152 particles,
5 frames, images of 320 x 240). One Numba thread per task, so that the runs are
deterministic and the two workers fit the two cores of CI.
"""

import json
import os
import signal

import h5py
import numpy as np
import pytest

import golden_cases as g
from sphpipe.batch import ClusterSpec, grid_points, open_client, outcome, run_batch
from sphpipe.batch.index import read_journal
from sphpipe.io.meshes import DEFAULT_FORMAT, read_mesh

pytest.importorskip("pyvista")

GRID = [("objects.warm.temperature", [300.0, 330.0]),
        ("materials.water.gas_constant", [100.0, 200.0])]
FRAMES = g.SCENE_FRAMES
# a point's outputs: its frame file, a mesh and an image per frame, the movie
OUTPUTS = 1 + 2 * FRAMES + 1
MESH_FORMATS = DEFAULT_FORMAT.split(",")  # run_batch without ``surface``: the default


@pytest.fixture(scope="module")
def cluster():
    with open_client(ClusterSpec(workers=2, threads=1)) as (client, threads):
        assert threads == 1 and len(client.scheduler_info()["workers"]) == 2
        yield client


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("batch")
    path = d / "warm_cold.toml"
    path.write_text(g.SCENE)
    return str(path)


def _outputs(folder, name):
    base = os.path.join(folder, name)
    return ([os.path.join(base, "warm_cold.h5")]
            + [os.path.join(base, "meshes", f"frame_{k:06d}.{ext}") for k in range(FRAMES)
               for ext in MESH_FORMATS]
            + [os.path.join(base, "png", f"frame_{k:06d}.png") for k in range(FRAMES)]
            + [os.path.join(base, "png", "movie.mp4")])


def _files(folder):
    out = {}
    for root, _, names in os.walk(folder):
        for n in names:
            p = os.path.join(root, n)
            out[os.path.relpath(p, folder)] = os.stat(p).st_mtime_ns
    return out


@pytest.fixture(scope="module")
def swept(cluster, scene, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("sweep"))
    points = grid_points(scene, GRID)
    seen, settled = [], {}

    def progress(done, total, info):
        seen.append((done, total))
        try:  # each point's record as the index first shows it settled
            with open(os.path.join(out, "sweep.json")) as fh:
                for e in json.load(fh)["points"]:
                    if e["status"] == "done":
                        settled.setdefault(e["name"], e)
        except OSError:
            pass

    r = run_batch(points, out, spec=ClusterSpec(threads=1), client=cluster, progress=progress)
    seen.append(settled)
    return out, points, r, seen


def test_a_2x2_sweep_gives_four_runs_and_the_index(swept):
    out, points, r, seen = swept
    names = [p.name for p in points]
    assert sorted(d for d in os.listdir(out) if os.path.isdir(os.path.join(out, d))) == sorted(names)
    assert not r.failed and r.did_work
    for p in points:
        for path in _outputs(out, p.name):
            assert os.path.getsize(path) > 0, path
        with h5py.File(os.path.join(out, p.name, "warm_cold.h5"), "r") as f:
            assert bool(f.attrs["complete"]) and len(f["frames"]) == FRAMES
            # the point's grid values reached its simulation
            assert f.attrs["overrides"] == "\n".join(p.overrides)
    with open(os.path.join(out, "sweep.json")) as fh:
        index = json.load(fh)["points"]
    assert [e["name"] for e in index] == names
    for e, p in zip(index, points):
        assert e["status"] == "done" and e["values"] == p.values
        assert e["outcome"] == outcome(os.path.join(out, p.name, "warm_cold.h5"))
        assert e["outcome"]["frames"] == FRAMES and e["outcome"]["particles"] == 152
        assert e["outcome"]["bodies"] == 0 and e["outcome"]["solid_share"] == 0.0
        assert e["wall_seconds"] > 0
    # the stiffer liquid (gas_constant 200) runs another flow than the softer one
    speed = {tuple(e["values"].values()): e["outcome"]["max_speed"] for e in index}
    assert speed[(300.0, 100.0)] != speed[(300.0, 200.0)]
    # the bar counted every task of every point, and ended at its total
    assert seen[-2] == (4 * (2 + 2 * FRAMES), 4 * (2 + 2 * FRAMES))
    # a point's record, once settled, is not rewritten as the others finish (its wall
    # time is its own: from its first task to its last)
    settled = seen[-1]
    assert len(settled) >= 3  # (the last point may settle with the final write)
    for e in index:
        if e["name"] in settled:
            assert settled[e["name"]] == e, e["name"]


def test_every_output_of_the_sweep_was_produced_once(swept):
    out, points, _, _ = swept
    produced = [os.path.join(out, e["output"]) for e in read_journal(os.path.join(out, "batch.log"))]
    expected = [q for p in points for q in _outputs(out, p.name)]
    assert sorted(produced) == sorted(expected)  # each once, none missing, nothing else


def test_a_second_run_of_the_sweep_does_nothing(swept):
    out, points, _, _ = swept
    before = _files(out)
    with open(os.path.join(out, "sweep.json")) as fh:
        text = fh.read()
    # nothing to do starts no cluster: this scheduler address has nobody behind it
    r = run_batch(points, out, spec=ClusterSpec(scheduler="tcp://127.0.0.1:9"))
    assert not r.did_work and not r.failed
    assert [e["status"] for e in r.points] == ["done"] * 4
    with open(os.path.join(out, "sweep.json")) as fh:
        assert fh.read() == text
    assert _files(out) == before, "an up-to-date sweep must not touch any file"


def test_a_worker_killed_mid_batch_loses_only_its_task(cluster, swept, scene, tmp_path):
    """SIGKILL of a worker process while it renders: the scheduler runs its task again
    on the other worker (and the restarted one); every output is produced exactly once
    and equals the undisturbed sweep's."""
    ref, _, _, _ = swept
    points = grid_points(scene, [(GRID[0][0], [300.0]), GRID[1]])
    out = str(tmp_path)
    pids = cluster.run(os.getpid)
    killed = []

    def progress(done, total, info):
        # both simulations and every surface are done: images are being drawn
        if not killed and done >= 2 * (1 + FRAMES) + 1:
            busy = [w for w, tasks in cluster.processing().items() if tasks]
            if busy:
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(pids[busy[0]])

    r = run_batch(points, out, spec=ClusterSpec(threads=1), client=cluster, progress=progress)
    assert killed, "no worker was busy when the images were drawn"
    assert killed[0] not in cluster.run(os.getpid).values()
    assert not r.failed and [e["status"] for e in r.points] == ["done", "done"]
    produced = [os.path.join(out, e["output"]) for e in read_journal(os.path.join(out, "batch.log"))]
    expected = [q for p in points for q in _outputs(out, p.name)]
    assert sorted(produced) == sorted(expected)
    assert not [n for n in _files(out) if ".partial" in n]
    for p in points:
        mine, theirs = _outputs(out, p.name), _outputs(ref, p.name)
        with h5py.File(mine[0], "r") as a, h5py.File(theirs[0], "r") as b:
            for k in range(FRAMES):
                assert np.array_equal(a["frames"][f"{k:06d}"]["position"][()],
                                      b["frames"][f"{k:06d}"]["position"][()])
        meshes = slice(1, 1 + len(MESH_FORMATS) * FRAMES)  # the default format(s) per frame
        for a, b in zip(mine[meshes], theirs[meshes]):
            # (read_mesh gives every format's arrays one set of names; a header has a date)
            (pa, fa, da), (pb, fb, db) = read_mesh(a), read_mesh(b)
            assert np.array_equal(pa, pb) and np.array_equal(fa, fb), a
            assert sorted(da) == sorted(db) == [
                "normals", "object_id", "phase", "temperature", "velocity"]
            for name in da:
                assert np.array_equal(da[name], db[name]), (a, name)
        import imageio.v3 as iio

        for a, b in zip(mine[meshes.stop:-1], theirs[meshes.stop:-1]):
            assert np.array_equal(iio.imread(a), iio.imread(b)), a
        assert len(list(iio.imiter(mine[-1]))) == FRAMES


def test_a_simulation_task_tells_each_frame_it_writes_as_a_dask_event(cluster, scene, tmp_path):
    """The news the batch's progress line shows ("simulating, 3/5 frames written"): one
    event per frame on the topic the task is given, frame 0 first (written as it starts)."""
    import time

    from sphpipe.batch import Point
    from sphpipe.batch.tasks import simulate_task

    topic, got = "sphpipe-progress-test", []
    cluster.subscribe_topic(topic, lambda event: got.append(event[1]))
    try:
        r = cluster.submit(simulate_task, Point(name="p", scene=scene), str(tmp_path), 1.0, 1,
                           False, None, topic, pure=False).result()
        deadline = time.monotonic() + 30
        while len(got) < FRAMES and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        cluster.unsubscribe_topic(topic)
    assert r["wrote"]
    # (Dask adds the worker's address to each)
    assert [(e["point"], e["frames"], e["total"]) for e in got] == [
        ("p", k, FRAMES) for k in range(1, FRAMES + 1)]


def test_a_simulation_whose_worker_dies_goes_on_from_its_checkpoint(cluster, scene, tmp_path):
    """SIGKILL of the worker running a simulation once it has written a checkpoint: the
    scheduler runs the task again, which goes on from the checkpoint (not from t = 0),
    and the frames are those of an undisturbed simulation."""
    import threading
    import time

    from sphpipe.batch import Point
    from sphpipe.scene import load_scene
    from sphpipe.sim.run import simulate

    sets = ("simulation.duration=0.3", "simulation.checkpoint_every=2")  # 13 frames
    point = Point(name="long", scene=scene, overrides=sets)
    out = str(tmp_path / "batch")
    ckpt = os.path.join(out, "long", "warm_cold.h5.ckpt")
    pids = cluster.run(os.getpid)
    result, killed = [], []
    t = threading.Thread(target=lambda: result.append(run_batch(
        [point], out, spec=ClusterSpec(threads=1), client=cluster)))
    t.start()
    deadline = time.monotonic() + 120
    while not killed and t.is_alive() and time.monotonic() < deadline:
        if os.path.exists(ckpt):
            busy = [w for w, keys in cluster.processing().items()
                    if any(k.startswith("simulate-long") for k in keys)]
            if busy:
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(busy[0])
        time.sleep(0.01)
    t.join(timeout=300)
    assert killed, "the simulation ended before a checkpoint was seen"
    (r,) = result
    rec = r.points[0]
    assert rec["status"] == "done" and rec["outcome"]["frames"] == 13
    assert rec["resumed_from"] >= 2  # went on from a checkpoint, not from frame 0
    ref = str(tmp_path / "ref.h5")
    simulate(load_scene(scene, overrides=sets), ref)
    with h5py.File(os.path.join(out, "long", "warm_cold.h5"), "r") as a, h5py.File(ref, "r") as b:
        assert bool(a.attrs["complete"])
        for k in range(13):
            assert np.array_equal(a["frames"][f"{k:06d}"]["position"][()],
                                  b["frames"][f"{k:06d}"]["position"][()]), k


def test_a_point_that_blows_up_is_recorded_failed_and_the_others_finish(cluster, scene, tmp_path):
    """A point whose simulation stops on dt_min (a 50 m/s block needs 0.16 ms steps) fails
    with the simulation's one line in the index; its frames stay, its later stages are
    not run; the other point runs through."""
    from sphpipe.batch import Point

    fast = ("objects.warm.velocity=[50, 0, 0]", "simulation.dt_min=5e-4")
    points = [Point(name="fast", scene=scene, overrides=fast),
              Point(name="calm", scene=scene)]
    out = str(tmp_path)
    r = run_batch(points, out, spec=ClusterSpec(threads=1), client=cluster)
    assert r.failed == ["fast"]
    bad, good = r.points
    assert bad["status"] == "failed" and good["status"] == "done"
    assert bad["error"].startswith("blow-up while computing frame 1 at step 0")
    assert "fell below dt_min" in bad["error"] and "\n" not in bad["error"]
    assert bad["outcome"]["frames"] == 1 and bad["outcome"]["complete"] is False
    assert not os.path.exists(os.path.join(out, "fast", "meshes"))
    assert os.path.exists(os.path.join(out, "calm", "png", "movie.mp4"))
    with open(os.path.join(out, "sweep.json")) as fh:
        assert [p["status"] for p in json.load(fh)["points"]] == ["failed", "done"]


def test_a_running_scheduler_is_reached_at_its_address(cluster, swept, scene, tmp_path):
    """--scheduler tcp://HOST:PORT: the batch connects to a cluster it did not start (this
    module's), leaves it running, and its run equals the sweep's (same frames)."""
    from sphpipe.batch import Point

    ref, points, _, _ = swept
    p = Point(name=points[0].name, scene=scene, overrides=points[0].overrides,
              values=points[0].values)
    address = cluster.scheduler_info()["address"]
    r = run_batch([p], str(tmp_path), spec=ClusterSpec(scheduler=address, threads=1))
    assert r.did_work and not r.failed and r.points[0]["status"] == "done"
    assert len(cluster.scheduler_info()["workers"]) == 2  # still up
    with h5py.File(os.path.join(tmp_path, p.name, "warm_cold.h5"), "r") as a, \
            h5py.File(os.path.join(ref, p.name, "warm_cold.h5"), "r") as b:
        for k in range(FRAMES):
            assert np.array_equal(a["frames"][f"{k:06d}"]["position"][()],
                                  b["frames"][f"{k:06d}"]["position"][()])
