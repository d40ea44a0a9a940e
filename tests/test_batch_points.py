"""Sweeps and batches without a cluster: the grid, the sweep file, the local cluster's
size and the Slurm / PBS job scripts (sphpipe/batch/points.py, cluster.py)."""

import os
import subprocess
import sys

import pytest

from sphpipe.batch import BatchError, grid_points, local_size, parse_grid, read_sweep_file
from sphpipe.batch.points import scene_points, split_values


def test_grid_values_are_toml_values_split_at_top_level_commas():
    assert split_values("[1, 2],[3, 4]") == ["[1, 2]", "[3, 4]"]
    assert split_values('"a,b", c') == ['"a,b"', "c"]
    key, values = parse_grid("materials.wax.melting_point=310,320.5")
    assert key == "materials.wax.melting_point" and values == [310, 320.5]
    assert parse_grid("simulation.solver=wcsph,\"dfsph\"")[1] == ["wcsph", "dfsph"]
    assert parse_grid("objects.0.velocity=[0, 0, 1],[0, 0, -1]")[1] == [[0, 0, 1], [0, 0, -1]]
    assert parse_grid("render.shadows=true,false")[1] == [True, False]
    for bad in ("materials.wax.melting_point", "=1,2", "k=", "k=1,,2"):
        with pytest.raises(BatchError, match="--grid"):
            parse_grid(bad)


def test_the_points_are_the_product_in_grid_order_named_from_their_values():
    grid = [("materials.wax.melting_point", [310.0, 320.0]),
            ("simulation.solver", ["wcsph", "dfsph", "auto"])]
    pts = grid_points("scene.toml", grid, overrides=("simulation.duration=0.5",))
    assert len(pts) == 6  # 2 x 3
    assert [p.name for p in pts[:3]] == ["melting_point=310_solver=wcsph",
                                         "melting_point=310_solver=dfsph",
                                         "melting_point=310_solver=auto"]
    # base assignments first, then the point's values as --set texts (TOML)
    assert pts[4].overrides == ("simulation.duration=0.5", "materials.wax.melting_point=320.0",
                                "simulation.solver=\"dfsph\"")
    assert pts[4].values == {"materials.wax.melting_point": 320.0, "simulation.solver": "dfsph"}
    assert len({p.name for p in pts}) == 6


def test_keys_with_the_same_last_part_are_told_apart_and_names_are_folder_safe():
    pts = grid_points("s.toml", [("materials.wax.melting_point", [310]),
                                 ("materials.ice.melting_point", [273]),
                                 ("objects.0.velocity", [[0, 0, -1.5]]),
                                 ("name", ["a/b c"])])
    assert pts[0].name == "wax.melting_point=310_ice.melting_point=273_velocity=0-0--1.5_name=a-b-c"
    assert os.sep not in pts[0].name


def test_bad_grids_are_one_line_errors():
    with pytest.raises(BatchError, match="at least one --grid"):
        grid_points("s.toml", [])
    with pytest.raises(BatchError, match="given twice"):
        grid_points("s.toml", [("a.b", [1]), ("a.b", [2])])
    with pytest.raises(BatchError, match="share the folder"):
        grid_points("s.toml", [("a.b", [1, 1])])
    with pytest.raises(BatchError, match="named dam_break"):
        scene_points(["scenes/dam_break.toml", "other/dam_break.toml"])


def test_a_sweep_file_holds_the_scene_scale_assignments_and_grid(tmp_path):
    (tmp_path / "sub").mkdir()
    f = tmp_path / "sub" / "study.toml"
    # a bare dotted key in [grid] is a nested table to TOML: the same key path to us
    f.write_text('scene = "../scenes/wax.toml"\nscale = 0.5\nset = ["simulation.duration=1"]\n'
                 '[grid]\nmaterials.wax.melting_point = [310, 320]\n'
                 '"simulation.solver" = ["wcsph"]\n')
    d = read_sweep_file(str(f))
    assert d["scene"] == os.path.normpath(str(tmp_path / "scenes" / "wax.toml"))
    assert d["scale"] == 0.5 and d["overrides"] == ("simulation.duration=1",)
    assert d["grid"] == [("materials.wax.melting_point", [310, 320]),
                         ("simulation.solver", ["wcsph"])]
    f.write_text('scene = "s.toml"\ngrdi = 1\n[grid]\na = [1]\n')
    with pytest.raises(BatchError, match=r"study.toml: unknown key `grdi`"):
        read_sweep_file(str(f))
    f.write_text('scene = "s.toml"\n[grid]\na = 1\n')
    with pytest.raises(BatchError, match=r"grid.a: expected a non-empty list"):
        read_sweep_file(str(f))


def test_a_local_cluster_never_has_more_threads_than_cores():
    assert local_size(None, None, points=4, cores=8) == (4, 2)   # a worker per point
    assert local_size(None, None, points=12, cores=8) == (8, 1)  # at most the cores
    assert local_size(None, None, points=1, cores=8) == (1, 8)
    assert local_size(2, None, points=12, cores=8) == (2, 4)
    assert local_size(None, 4, points=12, cores=8) == (2, 4)
    with pytest.raises(BatchError, match="--workers 2 x --threads 2 = 4 threads on 2 cores"):
        local_size(2, 2, points=4, cores=2)


@pytest.mark.parametrize("kind, lines", [
    ("slurm", ["#SBATCH -p short", "#SBATCH -A proj", "#SBATCH --cpus-per-task=4",
               "#SBATCH -t 02:00:00"]),
    ("pbs", ["#PBS -q short", "#PBS -A proj", "#PBS -l select=1:ncpus=4:mem=16GB",
             "#PBS -l walltime=02:00:00"]),
])
def test_cluster_jobs_book_the_threads_and_run_one_task_at_a_time(kind, lines):
    """The job script dask-jobqueue would submit: the queue, account, time and cores
    asked for; one Dask thread per worker (--nthreads 1) whose tasks use the booked
    cores as Numba threads."""
    from sphpipe.batch import ClusterSpec
    from sphpipe.batch.cluster import jobqueue_cluster

    spec = ClusterSpec(kind=kind, workers=3, threads=4, queue="short", account="proj",
                       walltime="02:00:00", memory="16GB")
    cluster = jobqueue_cluster(spec, 4)
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    for line in lines + ["export NUMBA_NUM_THREADS=4", "export OMP_NUM_THREADS=1"]:
        assert line in script.splitlines(), (line, script)
    assert "--nthreads 1 " in script


def _sphpipe(args, cwd):
    return subprocess.run([sys.executable, "-m", "sphpipe.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_sweep_errors_are_one_line_with_exit_2_and_start_nothing(tmp_path):
    from tiny_scene import TINY

    (tmp_path / "s.toml").write_text(TINY)
    r = _sphpipe(["sweep", "s.toml", "-o", "out", "--grid", "materials.water.gas_constant"],
                 tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "--grid materials.water.gas_constant: expected key.path=value1,value2" in r.stderr
    # a point whose scene is invalid is named, before any cluster starts
    r = _sphpipe(["sweep", "s.toml", "-o", "out", "--grid",
                  "materials.water.gas_constant=100,-5"], tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith("error: point gas_constant=-5: s.toml: materials.water.gas_constant")
    assert not (tmp_path / "out" / "gas_constant=100").exists()
    r = _sphpipe(["sweep", "s.toml", "-o", "out", "--grid", "materials.water.gas_constant=1,2",
                  "--workers", "64", "--threads", "64"], tmp_path)
    assert r.returncode == 2 and "threads on" in r.stderr and r.stderr.count("\n") == 1


def test_the_shipped_sweep_file_gives_four_valid_scenes():
    """sweeps/wax_ball_melting.toml (docs/batch.md's example): 2 x 2 points, each a scene
    that loads, with the point's values in it."""
    from sphpipe.scene import load_scene

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    d = read_sweep_file(os.path.join(root, "sweeps", "wax_ball_melting.toml"))
    points = grid_points(d["scene"], d["grid"], d["overrides"])
    assert [p.name for p in points] == [
        "melting_point=330_temperature=400", "melting_point=330_temperature=450",
        "melting_point=345_temperature=400", "melting_point=345_temperature=450"]
    for p in points:
        s = load_scene(p.scene, scale=d["scale"], overrides=p.overrides).scene
        assert s.simulation.duration == 1.0
        assert s.materials["wax"].melting_point == p.values["materials.wax.melting_point"]
        assert s.heat_sources[0].temperature == p.values["heat_sources.plate.temperature"]


def test_a_retried_task_journals_an_output_once(tmp_path):
    # a task retried after its worker died between writing its output and journaling it
    # finds the output made (wrote False): journal_missing adds the line the dead attempt
    # did not, and nothing for an output the journal already names
    from sphpipe.batch.index import journal, journal_missing, read_journal

    log = str(tmp_path / "batch.log")
    a, b = str(tmp_path / "p" / "run.h5"), str(tmp_path / "p" / "meshes" / "frame_000000.ply")
    journal(log, a, "simulate", 0.0)
    journal_missing(log, a, "simulate", 0.0)   # the journal has it: no second line
    journal_missing(log, b, "reconstruct", 0.0)  # the dead attempt's output: one line
    journal_missing(log, b, "reconstruct", 0.0)
    assert [(r["output"], r["task"]) for r in read_journal(log)] == [
        ("p/run.h5", "simulate"), ("p/meshes/frame_000000.ply", "reconstruct")]


def test_surface_options_reconstruct_would_refuse_stop_the_batch_before_it_starts(tmp_path):
    # checked against each point's particle spacing (TINY: 0.05 m, so iso must lie in
    # (-0.03, 0.07) m) before anything is simulated: the scheduler address has nobody
    # behind it, and no point folder is made
    from sphpipe.batch import ClusterSpec, run_batch
    from tiny_scene import TINY

    (tmp_path / "s.toml").write_text(TINY)
    points = grid_points(str(tmp_path / "s.toml"), [("simulation.duration", [0.01, 0.02])])
    spec = ClusterSpec(scheduler="tcp://127.0.0.1:9")
    for surface, line in (
            ({"iso": 0.07}, "point duration=0.01: surface parameters: iso must be between "
                            "-0.03 and 0.07 m (-R and i_r - R), got 0.07"),
            ({"fmt": "vtu,gltf"}, "point duration=0.01: --format vtu,gltf: expected one of vtu, "
                                  "ply, vtk, obj, stl or several of them, comma-separated, "
                                  "each once (e.g. ply,vtu)")):
        with pytest.raises(BatchError) as e:
            run_batch(points, str(tmp_path / "out"), spec=spec, surface=surface)
        assert str(e.value) == line
    assert not [n for n in os.listdir(tmp_path / "out") if n.startswith("duration=")]
