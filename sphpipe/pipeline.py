"""`sphpipe run`: simulate -> reconstruct -> render, resuming at the first stale stage.

Each stage knows when its output is up to date, so a second run does nothing:

- simulate: the frame file exists, is complete, and was made from the same scene text,
  scale, overrides and sphpipe version (all stored in its root attributes); an
  incomplete one with a checkpoint of the same scene goes on from the checkpoint;
- reconstruct: each mesh's sidecar records the parameters and the frame's content;
- render: ``render.json`` records the settings and each image's source meshes, and the
  movie's source images.

Output layout in DIR: ``<scene>.h5`` (+ ``.xdmf``), ``meshes/``, ``png/`` with
``png/movie.mp4``. No click and no PyVista at import time.
"""

import os

import h5py

from .identity import run_key, stored_run_key
from .io.xdmf import write_xdmf
from .scene import load_scene


def simulation_up_to_date(h5, loaded):
    """Whether the frame file ``h5`` is complete and was made from this very scene (its
    text, scale, overrides) by this sphpipe version (identity.run_key): the simulation
    stage can be skipped."""
    try:
        with h5py.File(h5, "r") as f:
            a = f.attrs
            return (bool(a.get("complete", False))
                    and stored_run_key(a) == run_key(loaded))
    except (OSError, KeyError, TypeError, ValueError):
        return False


def _resumable(h5, loaded):
    """Whether the frame file ``h5`` is a stopped run of this very scene with a checkpoint
    to go on from (sim/checkpoint.py)."""
    from .sim import checkpoint

    try:
        return (os.path.exists(h5) and checkpoint.matches(
            checkpoint.read_attrs(checkpoint.checkpoint_path(h5)), loaded))
    except checkpoint.CheckpointError:
        return False


def simulate_stage(loaded, h5, force=False, progress=None, stop=None):
    """The simulate stage of ``run``: nothing when ``h5`` is complete and made from this
    very scene (unless ``force``), on from the checkpoint of a stopped or killed run of
    it, else from the start. Returns (message, did_work, resumed_from: the frame it went
    on from, or None); raises SimulationFailed or SimulationStopped."""
    from .sim.run import simulate

    if not force and simulation_up_to_date(h5, loaded):
        if not os.path.exists(h5[:-3] + ".xdmf"):
            write_xdmf(h5)
        return f"up to date ({h5})", False, None
    resume = not force and _resumable(h5, loaded)
    r = simulate(loaded, h5, progress=progress, stop=stop, resume=resume)
    if r.error:
        raise SimulationFailed(r.error)
    if r.interrupted:
        raise SimulationStopped(r.interrupted, f"t = {r.time:.4g} s, {r.frames} of "
                                               f"{r.total_frames} frames in {h5}")
    how = f"frames {r.resumed_from}..{r.frames - 1} resumed" if resume else f"{r.frames} frames"
    return (f"{how} of {r.particles} particles, {r.wall_seconds:.1f} s -> {h5}", True,
            r.resumed_from)


def run_pipeline(scene_path, out_dir, scale=1.0, overrides=(), by=None, workers=1,
                 force=False, progress=None, stop=None, surface=None, looks=None,
                 frames=None):
    """Run every stage that is out of date; returns a list of (stage, message, did_work)
    (with ``.bad``: the damaged frames reconstruct skipped, one line each) and the movie.

    ``surface``: reconstruct_file's keywords (fmt, correction, radius, ...; ``by`` and
    ``workers`` may also be given alone), ``looks``: render_meshes' (color_by,
    resolution, colormap, shadows, clip, see_through, camera, azimuth, elevation,
    distance, camera_position, focal_point, fps; None leaves the scene's). ``frames``: the
    frames to reconstruct and render (``--frames`` text, io.frames.parse_frames; None:
    all); the simulation always runs whole. ``progress(stage, done,
    total)`` is called as each stage advances; ``stop`` (see
    sim.run.simulate) ends the simulation at a checkpoint (SimulationStopped). A frame
    file left by a stopped or killed run of the same scene goes on from its checkpoint. Raises SceneError,
    FormatError, RenderError or RenderUnavailable with one-line messages; a blow-up in the
    simulation raises SimulationFailed and leaves the later stages alone.
    """
    from .render.images import render_meshes
    from .surface.run import check_surface, reconstruct_file

    loaded = load_scene(scene_path, scale=scale, overrides=overrides)
    os.makedirs(out_dir, exist_ok=True)
    stem = os.path.splitext(os.path.basename(str(scene_path)))[0]
    h5 = os.path.join(out_dir, f"{stem}.h5")
    mesh_dir = os.path.join(out_dir, "meshes")
    png_dir = os.path.join(out_dir, "png")
    report = _Report()

    def stage(name):
        return (lambda done, total, *rest: progress(name, done, total)) if progress else None

    surface = dict(dict(by=by, workers=workers), **(surface or {}))
    # the surface options checked now, not after the simulation (FormatError, one line)
    check_surface(loaded.spacing, **{k: v for k, v in surface.items() if k != "workers"})
    msg, did, _ = simulate_stage(loaded, h5, force=force, progress=stage("simulate"),
                                 stop=stop)
    report.append(("simulate", msg, did))
    r = reconstruct_file(h5, mesh_dir, frames=frames, force=force,
                         progress=stage("reconstruct"), **surface)
    report.append(("reconstruct", f"{r['written']} meshes written, {r['skipped']} up to date "
                                  f"-> {mesh_dir}", r["written"] > 0))
    report.bad = r["bad"]
    r = render_meshes(mesh_dir, png_dir, movie=True, force=force, progress=stage("render"),
                      frames=frames, **{k: v for k, v in (looks or {}).items() if v is not None})
    report.append(("render", f"{r['written']} images written, {r['skipped']} up to date; "
                             f"movie {r['movie']}", r["written"] > 0 or r.get("movie_written")))
    return report, r["movie"]


class _Report(list):
    """(stage, message, did_work) per stage; ``bad``: a line per damaged frame skipped."""

    bad = ()


class SimulationFailed(RuntimeError):
    """The simulation blew up (str: the solver's one-line message)."""


class SimulationStopped(RuntimeError):
    """A signal stopped the simulation at a checkpoint (``signum``; str: where)."""

    def __init__(self, signum, where):
        super().__init__(where)
        self.signum = int(signum)
