"""`sphpipe sweep` and `sphpipe batch`: the command-line layer over sphpipe.batch.

register(main) adds them to the command group (cli.py calls it).
"""

import click

from .cli_common import (Progress, fail, frames_option, options, progress_option, render_kwargs,
                         render_options, surface_kwargs, surface_options)

_cluster_options = options(
    click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
                 help="Send the tasks to this running Dask scheduler (its workers must see "
                      "the output folder: a shared file system)."),
    click.option("--cluster", "cluster", default="local", show_default=True,
                 type=click.Choice(["local", "slurm", "pbs"]),
                 help="Without --scheduler: a local cluster of worker processes, or Slurm / "
                      "PBS jobs started through dask-jobqueue (one worker per job)."),
    click.option("--workers", default=None, type=click.IntRange(min=1),
                 help="Dask workers (local) or jobs (slurm, pbs); each runs one task at a "
                      "time [default local: one per point, at most the cores; jobs: 1]."),
    click.option("--threads", default=None, type=click.IntRange(min=1),
                 help="Numba threads per task [default local: the cores shared out among "
                      "the workers; slurm/pbs: 1, the cores each job books; --scheduler: the "
                      "workers' NUMBA_NUM_THREADS]. Local workers x threads may not exceed "
                      "the cores."),
    click.option("--queue", default=None, help="slurm/pbs: the queue (partition)."),
    click.option("--account", default=None, help="slurm/pbs: the account to charge."),
    click.option("--walltime", default="01:00:00", show_default=True,
                 help="slurm/pbs: each job's time limit (HH:MM:SS)."),
    click.option("--memory", default="8GB", show_default=True,
                 help="slurm/pbs: each job's memory."),
)

_common_options = options(
    click.option("-o", "--output", "output", required=True, type=click.Path(file_okay=False),
                 help="Folder for the runs (one sub-folder each), the index and batch.log."),
    click.option("--scale", type=float, default=None,
                 help="Resolution factor of every run: the particle spacing is divided by it "
                      "[default: a sweep file's `scale`, else 1]."),
    click.option("--set", "overrides", multiple=True, metavar="KEY.PATH=VALUE",
                 help="Override a scene value in every run (repeatable)."),
    surface_options, render_options,
    frames_option("reconstruct and render in every run (the simulations always run whole)"),
    click.option("--force", is_flag=True, help="Redo every stage of every run."),
    _cluster_options, progress_option,
)


def _run(points, index, about, o):
    """Run the batch ``points`` with the commands' options ``o`` and a bar over its tasks;
    print a line per point; exit 3 when a point failed."""
    from .batch import BatchError, ClusterSpec, run_batch

    output = o["output"]
    surface = surface_kwargs(o)
    looks = render_kwargs(o)
    spec = ClusterSpec(scheduler=o["scheduler"], kind=o["cluster"], workers=o["workers"],
                       threads=o["threads"], queue=o["queue"], account=o["account"],
                       walltime=o["walltime"], memory=o["memory"])
    bar = Progress("batch", o["progress"], unit="task")
    import signal

    from .sim.signals import StopOnSignals

    # SIGINT: stop at once; recorded too, so run_batch raises again after the next task
    # should a library waiting inside its loop have swallowed it
    interrupted = StopOnSignals((signal.SIGINT,), at_once=True)
    try:
        with interrupted:
            r = run_batch(points, output, spec=spec, scale=o["scale"], surface=surface,
                          looks=looks, frames=o["frame_spec"], force=o["force"], progress=bar,
                          index=index,
                          about=about, announce=lambda line: click.echo(line, err=True),
                          stop=interrupted)
    except BatchError as e:
        bar.close()
        fail(str(e))
    except KeyboardInterrupt:
        bar.close()
        fail(f"interrupted; finished outputs are kept in {output}: run the same command "
             "again to go on", 130)
    bar.close()
    for p in r.points:
        o = p.get("outcome") or {}
        figures = (f"{o['bodies']} bodies, solid {o['solid_share']:.0%}, max speed "
                   f"{o['max_speed']:.3g} m/s" if o else "")
        tail = f": {p['error']}" if p.get("error") else (f"  {figures}" if figures else "")
        click.echo(f"{p['name']:<32s} {p['status']}{tail}")
    if not r.did_work and not r.failed:
        click.echo("nothing to do: every run is up to date")
    click.echo(f"index: {r.index}")
    if r.failed:
        fail(f"{len(r.failed)} of {len(r.points)} runs failed: {', '.join(r.failed)}", 3)


@click.command(short_help="Run a scene over a grid of values (a parameter study) on Dask.")
@click.argument("scene", type=click.Path(dir_okay=False))
@click.option("--grid", "grids", multiple=True, metavar="KEY.PATH=V1,V2,...",
              help="Values of one scene key (TOML values, as --set takes them); the runs are "
                   "the product of every --grid (repeatable).")
@_common_options
def sweep(scene, grids, **o):
    """Run SCENE (a scene file, or a sweep file with a [grid] table) once per point of
    the grid, each through simulate, reconstruct and render in a folder named after its
    values, on a Dask cluster; OUTPUT/sweep.json indexes the points with each run's
    outcome. A second run does only what is missing.

    \b
    Examples:
      sphpipe sweep scenes/wax_ball_hot_plate.toml -o out/study --scale 0.5 \\
          --grid materials.wax.melting_point=330,345 --grid simulation.solver=wcsph,dfsph
      sphpipe sweep study.toml -o out/study --scheduler tcp://head:8786"""
    import tomllib

    from .batch import BatchError, grid_points, parse_grid, read_sweep_file
    from .batch.points import SWEEP_KEYS

    try:
        with open(scene, "rb") as fh:
            data = tomllib.load(fh)
        # without --grid a file of sweep keys only (or none: an empty file) is a sweep
        # file cut short or damaged, which read_sweep_file names with what it lacks
        is_sweep_file = "grid" in data or (not grids and set(data) <= set(SWEEP_KEYS))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        # unreadable: with --grid a scene, which load_scene names with the fault; without,
        # only a sweep file would do
        is_sweep_file = not grids
    try:
        grid, base = [], ()
        if is_sweep_file:
            sweep_file = read_sweep_file(scene)
            scene, grid, base = sweep_file["scene"], sweep_file["grid"], sweep_file["overrides"]
            if o["scale"] is None:
                o["scale"] = sweep_file["scale"]
        for text in grids:  # --grid adds a key, or replaces a sweep file's values for it
            key, values = parse_grid(text)
            grid = [(k, v) for k, v in grid if k != key] + [(key, values)]
        points = grid_points(scene, grid, tuple(base) + tuple(o["overrides"]))
        o["scale"] = 1.0 if o["scale"] is None else o["scale"]
    except BatchError as e:
        fail(str(e))
    about = {"sweep": {"scene": scene, "scale": o["scale"],
                       "set": list(base) + list(o["overrides"]), "grid": dict(grid)}}
    _run(points, "sweep.json", about, o)


@click.command(short_help="Run several scenes end to end on Dask (what make scenes does).")
@click.argument("scenes", nargs=-1, required=True, type=click.Path(dir_okay=False))
@_common_options
def batch(scenes, **o):
    """Run each of SCENES through simulate, reconstruct and render into OUTPUT/<scene>/,
    its simulations, surfaces and images as tasks on a Dask cluster; OUTPUT/batch.json
    indexes the runs. A second run does only what is missing.

    \b
    Examples:
      sphpipe batch scenes/*.toml -o out/scenes
      sphpipe batch scenes/fig*.toml -o out/paper --cluster slurm --workers 8 --threads 4"""
    from .batch import BatchError, scene_points

    try:
        points = scene_points(scenes, o["overrides"])
    except BatchError as e:
        fail(str(e))
    o["scale"] = 1.0 if o["scale"] is None else o["scale"]
    _run(points, "batch.json", {"batch": {"scale": o["scale"], "set": list(o["overrides"])}}, o)


def register(group):
    """Add `sweep` and `batch` to the click group ``group``."""
    group.add_command(sweep)
    group.add_command(batch)
