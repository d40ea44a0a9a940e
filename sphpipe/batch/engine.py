"""Run a batch of points (scenes, or a sweep's grid) through the whole pipeline on a Dask
cluster.

This process plans and the workers do the work. Per point, in order: the simulation (one
task); when it is done, the frames whose surfaces are missing or stale (a task per
frame); when every surface is there, the images (a task per frame, the camera fitted
to the whole sequence here); then the movie (a task). Planning uses the skip-if-done
rules of `sphpipe run`, so a second run of the same batch submits nothing and starts no
cluster. The cluster is started at the first task. A worker that dies loses only the task
it was running, which the scheduler runs again elsewhere; tasks are idempotent
(batch/tasks.py). The index (``sweep.json`` or ``batch.json``) is rewritten atomically
as each point finishes, and the journal ``batch.log`` gets a line per output produced.
"""

import contextlib
import dataclasses
import os
import time
import uuid

from ..io.frames import FormatError
from ..render.settings import RenderError
from ..scene import SceneError, load_scene
from .cluster import ClusterSpec, open_client
from .index import outcome, read_index, write_index
from .points import BatchError
from .progress import describe, units
from .tasks import movie_task, reconstruct_task, render_task, simulate_task

JOURNAL = "batch.log"
# recon and render tasks go before simulations still waiting, and movies before both:
# a point's pictures arrive while the other points simulate
PRIORITY = {"simulate": 0, "reconstruct": 1, "render": 1, "movie": 2}
POLL = 0.1  # s between looks at the tasks (and at the simulations' news) while none is back


@dataclasses.dataclass
class _Run:
    """This process's view of one point while the batch runs."""

    point: object
    folder: str
    loaded: object
    frames: int              # frames the scene will have (its duration x fps + 1)
    stage: str = "simulate"  # simulate, reconstruct, render, movie, done, failed
    pending: int = 0         # tasks of the stage not yet back
    plan: object = None
    written: int = 0
    did: bool = False        # a task of this point produced something in this batch
    started: float | None = None   # when its first task was sent (monotonic clock)
    finished: float | None = None  # when it settled
    sim: dict | None = None
    error: str | None = None
    outcome: dict | None = None
    ticks: int = 0           # of its units, how many are done
    sim_frames: int | None = None  # frames its running simulation has written (its news)
    bad: list = dataclasses.field(default_factory=list)

    @property
    def h5(self):
        return os.path.join(self.folder, f"{self.point.stem}.h5")

    @property
    def units(self):
        """Tasks of this point in all (progress.units: a simulation, a surface and an
        image per frame, a movie)."""
        return units(self.frames)


@dataclasses.dataclass
class BatchResult:
    """``points``: the index records in point order; ``did_work``: anything produced;
    ``failed``: names of the points that failed; ``index``: the index file."""

    points: list
    did_work: bool
    failed: list
    index: str


def run_batch(points, out_dir, spec=None, scale=1.0, surface=None, looks=None, force=False,
              progress=None, announce=None, index="sweep.json", about=None, client=None,
              stop=None, frames=None):
    """Run every stage of every point that is out of date.

    points : [Point]; each runs in ``out_dir``/<point.name>/ (<scene>.h5, meshes/, png/).
    spec : ClusterSpec (None: a local cluster sized to this machine); ``client``: a
        connected distributed.Client to use instead (then ``spec.threads`` is the Numba
        threads per task).
    surface : reconstruct_file's keywords (fmt, correction, influence_radius, radius,
        grid_spacing, by, smooth_iterations, decimate); ``looks``: render_meshes' (None
        values leave the scene's). ``frames``: the frames each run reconstructs and
        renders (``--frames`` text, io.frames.parse_frames; None: all); the
        simulations always run whole.
    progress(done, total, info) : after each task, and as a simulation writes a frame
        (its worker's news, a Dask event); ``info`` in words (progress.describe: the run
        furthest on, its stage, the runs running, done, waiting); always called from
        this thread. ``announce(line)``: the dashboard.
    stop() : true once the batch is to stop (a signal came): checked every POLL seconds,
        it raises KeyboardInterrupt there, so a Ctrl-C that a library waiting inside the
        loop swallowed still stops the batch (the cluster is closed on the way out).
    index : the index file's name in ``out_dir``; ``about``: what the batch is (the sweep's
        scene, grid, scale), stored in the index beside the points.

    Raises BatchError (a scene of a point is invalid, or ``surface`` holds a value that
    reconstruct would refuse for its particle spacing: nothing is started). Returns a
    BatchResult; a point whose simulation blew up or whose task failed is recorded as
    failed with its one-line error, and the others go on.
    """
    spec = spec or ClusterSpec()
    surface = dict(surface or {})
    looks = {k: v for k, v in (looks or {}).items() if v is not None}
    os.makedirs(out_dir, exist_ok=True)
    index_path = os.path.join(out_dir, index)
    log = os.path.join(os.path.abspath(out_dir), JOURNAL)
    from ..surface.run import check_surface

    runs = []
    for p in points:
        try:
            loaded = load_scene(p.scene, scale=scale, overrides=p.overrides)
        except SceneError as e:
            raise BatchError(f"point {p.name}: {e}" if p.values else str(e)) from None
        try:  # now, not after its simulation
            check_surface(loaded.spacing, **surface)
        except FormatError as e:
            raise BatchError(f"point {p.name}: {e}") from None
        runs.append(_Run(point=p, folder=os.path.join(out_dir, p.name), loaded=loaded,
                         frames=loaded.scene.simulation.frame_count))
    old = read_index(index_path)
    token = uuid.uuid4().hex[:8]
    topic = f"sphpipe-progress-{token}"  # the simulate tasks' news of each frame
    state = dict(done=0, client=None, threads=spec.threads, news=False)
    by_name = {r.point.name: r for r in runs}
    futures = {}
    stack = contextlib.ExitStack()

    def save():
        # a point not yet settled in this batch keeps its record of the last one
        doc = dict(about or {}, points=[
            old[r.point.name] if r.stage not in ("done", "failed") and r.point.name in old
            else _record(r, old.get(r.point.name)) for r in runs])
        write_index(index_path, doc)

    def report():
        if progress:
            progress(state["done"], sum(r.units for r in runs), describe(runs))

    def tick(run, n=1):
        n = max(0, min(n, run.units - run.ticks))
        run.ticks += n
        state["done"] += n
        if n:
            report()

    def news(event):
        """A simulate task's news (a Dask event, in the client's own thread): noted here,
        shown by the loop below."""
        msg = event[1]
        run = by_name.get(msg.get("point")) if isinstance(msg, dict) else None
        if run is not None and run.stage == "simulate":
            run.sim_frames = int(msg["frames"])
            state["news"] = True

    def submit(run, kind, fn, *args, label=""):
        if state["client"] is None:
            if client is not None:
                state["client"] = client
            else:
                state["client"], threads = stack.enter_context(
                    open_client(spec, points=len(runs), announce=announce))
                state["threads"] = spec.threads if spec.scheduler else threads
            from distributed import as_completed

            state["ac"] = as_completed(loop=state["client"].loop)
            state["client"].subscribe_topic(topic, news)
            stack.callback(state["client"].unsubscribe_topic, topic)
        if run.started is None:
            run.started = time.monotonic()
        args = [state["threads"] if a is _THREADS else a for a in args]
        fut = state["client"].submit(fn, *args, key=f"{kind}-{run.point.name}{label}-{token}",
                                     priority=PRIORITY[kind], pure=False)
        futures[fut.key] = (fut, run, kind)
        run.pending += 1
        state["ac"].add(fut)

    def settle(run, stage, error=None):
        """The point is done or failed: its outcome read off its frame file, the rest of
        its units counted, the index rewritten."""
        run.stage, run.error = stage, error
        run.finished = time.monotonic()
        if run.sim and "outcome" in run.sim:
            run.outcome = run.sim["outcome"]
        elif os.path.exists(run.h5):
            try:
                run.outcome = outcome(run.h5)
            except (FormatError, OSError, KeyError, IndexError):
                run.outcome = None
        tick(run, run.units)
        save()

    def fail(run, line):
        settle(run, "failed", line)

    def advance(run):
        """Plan the point's next stage here; submit its tasks, or move on when none."""
        try:
            while run.pending == 0 and run.stage not in ("done", "failed"):
                if run.stage == "simulate":
                    from ..pipeline import simulation_up_to_date

                    if force or not simulation_up_to_date(run.h5, run.loaded):
                        submit(run, "simulate", simulate_task, run.point, run.folder, scale,
                               _THREADS, force, log, topic)
                        return
                    tick(run)
                    run.stage = "reconstruct"
                elif run.stage == "reconstruct":
                    from ..surface.run import plan_reconstruct

                    run.plan = plan_reconstruct(run.h5, os.path.join(run.folder, "meshes"),
                                                frames=frames, force=force, **surface)
                    run.written = 0
                    run.frames = len(run.plan.chosen)  # the file's own (a blow-up: fewer)
                    tick(run, run.plan.skipped + len(run.plan.bad))
                    run.bad = list(run.plan.bad)
                    for k, digest in run.plan.todo:
                        submit(run, "reconstruct", reconstruct_task, run.plan.job, k, digest,
                               _THREADS, force, log, label=f"-{k:06d}")
                    if run.plan.todo:
                        return
                    _finish_surfaces(run)
                elif run.stage == "render":
                    from ..render.images import plan_meshes

                    run.plan = plan_meshes(os.path.join(run.folder, "meshes"),
                                           os.path.join(run.folder, "png"), force=force,
                                           frames=frames, **looks)
                    run.written = 0
                    tick(run, len(run.plan.pngs) - len(run.plan.todo))
                    for item in run.plan.todo:
                        submit(run, "render", render_task, run.plan.settings, run.plan.camera,
                               run.plan.key, item, force, log,
                               label=f"-{os.path.basename(item[0])[6:12]}")
                    if run.plan.todo:
                        return
                    run.stage = "movie"
                elif run.stage == "movie":
                    from ..render.images import movie_up_to_date

                    if force or run.written or not movie_up_to_date(run.plan):
                        submit(run, "movie", movie_task, run.plan, log)
                        return
                    run.stage = "done"  # settle counts the movie's unit
        except (FormatError, RenderError, OSError) as e:
            fail(run, str(e))
            return
        if run.stage == "done":
            settle(run, "done")

    def arrived(fut, run, kind):
        run.pending -= 1
        if run.stage == "failed":
            return  # a task of a point that failed already: its result is not needed
        if fut.status != "finished":
            exc = fut.exception()
            text = " ".join(str(exc).split()) or type(exc).__name__
            return fail(run, f"{kind} task failed: {type(exc).__name__}: {text}")
        r = fut.result()
        if "error" in r and kind != "reconstruct":  # (a damaged frame is named, not fatal)
            return fail(run, r["error"])  # settle counts the rest of its units
        if kind == "movie":  # the run's last unit: settle counts it, with the run done
            run.did = run.did or r["wrote"]
            return settle(run, "done")
        tick(run)
        if kind == "simulate":
            run.sim, run.did = r, run.did or r["wrote"]
            run.stage = "reconstruct"
        elif kind == "reconstruct":
            if "error" in r:
                run.bad.append(r["error"])
            else:
                run.written += int(r["wrote"])
                run.did = run.did or r["wrote"]
            if run.pending == 0:
                _finish_surfaces(run)
        elif kind == "render":
            run.plan.doc["frames"][os.path.basename(r["png"])] = r["signature"]
            run.written += int(r["wrote"])
            run.did = run.did or r["wrote"]
            if run.pending == 0:
                run.stage = "movie"
        advance(run)

    with stack:
        for run in runs:
            advance(run)
        ac = state.get("ac")
        while ac is not None and not ac.is_empty():
            if stop is not None and stop():
                raise KeyboardInterrupt
            back = ac.next_batch(block=False)
            if not back:
                if state["news"]:
                    state["news"] = False
                    report()
                time.sleep(POLL)
            for fut in back:
                _, run, kind = futures.pop(fut.key)
                arrived(fut, run, kind)
    save()
    records = [_record(r, old.get(r.point.name)) for r in runs]
    return BatchResult(points=records, did_work=any(r.did for r in runs),
                       failed=[r.point.name for r in runs if r.stage == "failed"],
                       index=index_path)


_THREADS = object()  # stands for the Numba threads per task, known once the cluster is up


def _finish_surfaces(run):
    from ..surface.run import finish_reconstruct

    finish_reconstruct(run.plan, run.written)
    run.stage = "render"


def _record(run, old):
    """The index record of ``run``; what was measured by an earlier batch (wall time,
    the simulation's message) is kept when this one did nothing for the point."""
    rec = {"name": run.point.name, "folder": run.point.name, "scene": run.point.scene,
           "values": run.point.values, "overrides": list(run.point.overrides),
           "status": {"done": "done", "failed": "failed"}.get(run.stage, "pending")}
    if run.error:
        rec["error"] = run.error
    if run.bad:
        rec["damaged_frames"] = sorted(run.bad)
    if run.stage == "done":
        rec["movie"] = os.path.join(run.point.name, "png", "movie.mp4")
    if run.did and run.started is not None and run.finished is not None:
        rec["wall_seconds"] = round(run.finished - run.started, 2)
        if run.sim and run.sim.get("wrote"):
            rec["simulate_seconds"] = round(run.sim["seconds"], 2)
            if run.sim.get("resumed_from") is not None:
                rec["resumed_from"] = run.sim["resumed_from"]
    elif old:
        for k in ("wall_seconds", "simulate_seconds", "resumed_from"):
            if k in old:
                rec[k] = old[k]
    if run.outcome is not None:
        rec["outcome"] = run.outcome
    return rec
