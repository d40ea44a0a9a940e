"""The tasks a batch sends to Dask workers: a point's simulation, a frame's surface, a
frame's image, a point's movie. Each is idempotent: it first looks whether its output is
already there and up to date (the skip-if-done rule of `sphpipe run`) and writes it
atomically (a temporary name, then a rename), so a task that the scheduler runs again,
because its worker died before reporting, produces nothing twice. Each returns a small
dict; an error the user must see is returned as ``error`` (one line), not raised, so the
scheduler does not retry what would fail again.
"""

import json
import os
import time

from ..threads import ThreadGovernor, limit_numba_threads
from .index import journal, journal_missing, outcome


def simulate_task(point, folder, scale, threads=None, force=False, log=None, topic=None):
    """Simulate ``point`` (a Point) into ``folder``/<scene>.h5, unless the frame file is
    complete and made from this very scene; a run killed before (its worker lost) goes on
    from its checkpoint. On a Dask worker, each frame written is news on the event
    ``topic`` (``{"point": name, "frames": written, "total": frames}``), which the
    batch's progress line shows. Returns dict(wrote, message, seconds, resumed_from,
    outcome) or dict(error)."""
    from ..io.frames import FormatError
    from ..pipeline import SimulationFailed, simulate_stage
    from ..scene import SceneError, load_scene
    from ..sim.checkpoint import CheckpointError

    started = time.time()
    limit_numba_threads(threads)
    # fewer threads while other processes (other points' tasks among them) take CPUs
    governor = ThreadGovernor()
    h5 = os.path.join(folder, f"{point.stem}.h5")
    try:
        loaded = load_scene(point.scene, scale=scale, overrides=point.overrides)
        os.makedirs(folder, exist_ok=True)
        with governor:
            message, wrote, resumed_from = simulate_stage(loaded, h5, force=force,
                                                          progress=_news(topic, point.name),
                                                          stop=governor.wrap_stop())
    except (SceneError, FormatError, CheckpointError, SimulationFailed) as e:
        return {"error": str(e), "seconds": time.time() - started}
    (journal if wrote else journal_missing)(log, h5, "simulate", started)
    return {"wrote": wrote, "message": message, "seconds": time.time() - started,
            "resumed_from": resumed_from, "outcome": outcome(h5)}


def _news(topic, name):
    """simulate's progress(frames written, total, ...) as a Dask event on ``topic`` per
    frame; None without a topic or outside a Dask worker (nobody to tell)."""
    if topic is None:
        return None
    from distributed import get_worker

    try:
        worker = get_worker()
    except ValueError:
        return None

    def send(written, total, *rest):
        worker.log_event(topic, {"point": name, "frames": int(written), "total": int(total)})
    return send


def reconstruct_task(job, frame, digest, threads=None, force=False, log=None):
    """The surface mesh(es) of one frame (surface.run.reconstruct_frame). Returns
    dict(frame, wrote) or dict(frame, error)."""
    from ..io.frames import FormatError
    from ..io.meshes import mesh_name
    from ..surface.run import PARTS, reconstruct_frame

    started = time.time()
    limit_numba_threads(threads)
    try:
        wrote = reconstruct_frame(job, frame, digest, force=force)
    except FormatError as e:
        return {"frame": frame, "error": f"{job['frames_path']}: {e}"}
    for tag, _ in PARTS[job["by"]]:
        for fmt in job["formats"]:
            (journal if wrote else journal_missing)(
                log, os.path.join(job["out_dir"], mesh_name(frame, fmt, tag)), "reconstruct",
                started)
    return {"frame": frame, "wrote": wrote}


# The canvas of the sequence this worker process drew last, kept for its next image:
# an off-screen window made per image cost 0.2 s more per 1280 x 720 image (measured).
# A worker runs one task at a time (one Dask thread), so one canvas serves them in turn.
_CANVAS = {}


def _canvas_for(settings, camera, key):
    from ..render.canvas import Canvas
    from ..render.offscreen import configure

    ident = json.dumps(key, sort_keys=True)
    if ident not in _CANVAS:
        for old in _CANVAS.values():
            old.close()
        _CANVAS.clear()
        configure()
        _CANVAS[ident] = Canvas(settings, camera, key["extent"])
    return _CANVAS[ident]


def render_task(settings, camera, key, item, force=False, log=None):
    """One frame's image (render.images.render_frames with one item). Returns
    dict(png, signature, wrote) or dict(png, error)."""
    from ..render.images import mesh_loader, render_frames
    from ..render.offscreen import RenderUnavailable
    from ..render.settings import RenderError

    started = time.time()
    out = {}

    def done(png, sig, wrote):
        out.update(png=png, signature=sig, wrote=wrote)

    try:
        render_frames(settings, camera, key, [item], mesh_loader(settings, camera),
                      force=force, done=done, canvas=_canvas_for(settings, camera, key))
    except (RenderError, RenderUnavailable) as e:
        return {"png": item[0], "error": str(e)}
    (journal if out["wrote"] else journal_missing)(log, out["png"], "render", started)
    return out


def movie_task(plan, log=None):
    """A point's movie from its images, and the render manifest (render.images.
    finish_render), once every image of the plan is recorded in ``plan.doc``: written
    when an image changed since the movie was made (the manifest on disk says which
    images the movie holds), so a retried task does not make it twice. Returns
    dict(movie, wrote)."""
    from ..render.images import finish_render, load_manifest

    started = time.time()
    disk = load_manifest(plan.out_dir)
    if disk.get("settings") == plan.key and "movie" in disk:
        plan.doc["movie"] = disk["movie"]
    r = finish_render(plan, movie=True)
    (journal if r["movie_written"] else journal_missing)(log, r["movie"], "movie", started)
    return {"movie": r["movie"], "wrote": r["movie_written"]}
