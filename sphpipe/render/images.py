"""Render a mesh folder (or a frame file's particles) to PNGs and an MP4.

One canvas (canvas.py: the look) draws every frame from one camera fitted to the action
over the whole sequence (or the scene's camera). Images are written under a temporary
name and renamed; ``render.json`` in the output folder records the settings and each
image's source, so a second run redraws only what changed.
"""

import dataclasses
import json
import os
import re
from dataclasses import dataclass

import numpy as np

from ..io.atomic import atomic_path, write_text
from ..phases import Phase
from .camera import VIEW_ANGLE, coherent_extent, resolve_camera
from .camera import CameraSpec, fit_camera  # noqa: F401 (the camera's names, here for callers)
from .canvas import LOOK_VERSION, Canvas
from .inputs import (CELL, file_signature, frame_particles, mesh_extents, mesh_sequence,
                     read_mesh, select_frames, source_and_frame, source_of, temperature_span)
from .settings import RenderError, settings_for

PNG_RE = re.compile(r"^frame_\d{6,}\.png$")
MANIFEST = "render.json"
MOVIE = "movie.mp4"


# ----------------------------------------------------------------------------- writing

def write_png(path, img, stamp=None):
    """Write ``img`` to ``path`` atomically; ``stamp`` (text) goes into the PNG's own
    ``sphpipe`` text chunk: what the image was drawn from, so that a task that is run
    again (its worker died after writing) knows the image is done (png_stamp)."""
    from PIL import Image, PngImagePlugin

    info = PngImagePlugin.PngInfo()
    if stamp is not None:
        info.add_text("sphpipe", stamp)
    # zlib level 1: 0.08 s for a 1280 x 720 frame against 0.25 s at PIL's default 6
    # (measured), for a file a third larger
    with atomic_path(path, ext="png") as tmp:
        Image.fromarray(np.asarray(img)).save(tmp, format="PNG", pnginfo=info,
                                              compress_level=1)


def png_stamp(path):
    """The ``sphpipe`` text chunk of the PNG ``path`` (write_png), or None."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            return im.text.get("sphpipe")
    except (OSError, ValueError, SyntaxError):
        return None


def write_movie(path, pngs, fps):
    """MP4 (H.264, yuv420p) of the PNGs in order, through imageio-ffmpeg's own ffmpeg."""
    import imageio.v2 as iio2
    import imageio.v3 as iio

    with atomic_path(path, ext="mp4") as tmp:
        w = iio2.get_writer(tmp, fps=fps, codec="libx264", pixelformat="yuv420p", quality=8,
                            macro_block_size=2, ffmpeg_log_level="error")
        try:
            for p in pngs:
                w.append_data(iio.imread(p))
        finally:
            w.close()


# ----------------------------------------------------------------------------- the loops

def load_manifest(out_dir):
    """The folder's render.json ({} when there is none, or it is damaged: it is only a
    record, rebuilt from the images' own stamps (png_stamp) without drawing them again)."""
    try:
        with open(os.path.join(out_dir, MANIFEST)) as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        return {}
    ok = isinstance(doc, dict) and all(isinstance(doc.get(k) or {}, dict)
                                       for k in ("frames", "extents"))
    return doc if ok else {}


def _save_manifest(out_dir, doc):
    # unchanged: an up-to-date run touches no file
    write_text(os.path.join(out_dir, MANIFEST), json.dumps(doc, indent=1, sort_keys=True))


def _bounds(boxes):
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    return lo, hi


@dataclass
class RenderPlan:
    """What a render of one sequence has to do: ``todo`` [(png, source, signature)] of
    ``pngs`` (every frame's image), the ``settings`` and fitted ``camera``, the manifest
    ``doc`` and its settings ``key``, and ``force`` (redraw everything)."""

    out_dir: str
    settings: object
    camera: tuple
    key: dict
    doc: dict
    todo: list
    pngs: list
    force: bool


def plan_render(frames, out_dir, settings, force=False, signature=None, extent=None,
                floor=None, have=None, cache=None):
    """The frames of ``frames`` {k: source} whose images in ``out_dir`` are missing or
    stale (``signature(source)``: JSON-able identity of the input; ``extent`` (lo, hi) of
    the action over the frames, which the camera is fitted to; ``floor`` (lo, hi): what
    the floor must reach, default ``extent``). Removes images of frames the source does
    not have (``have``: its frame numbers, default those of ``frames``, of which
    ``frames`` may be a selection). ``cache``: the extents to keep in the manifest
    (inputs.mesh_extents). Returns a RenderPlan."""
    os.makedirs(out_dir, exist_ok=True)
    camera = resolve_camera(settings.camera, extent, settings.resolution)
    doc = load_manifest(out_dir)
    box = (lambda b: None if b is None else [[float(v) for v in c] for c in b])
    # "extent" is what the floor covers (Canvas; batch.tasks makes its canvas from it),
    # "fit" what the camera frames
    key = dict(settings.as_dict(), camera=[list(c) for c in camera],
               extent=box(floor if floor is not None else extent), fit=box(extent),
               look=LOOK_VERSION)
    extents = doc.get("extents") if cache is None else cache
    if doc.get("settings") != key:
        doc = {"settings": key, "frames": {}}
    if extents:
        doc["extents"] = extents
    todo, pngs = [], []
    for k, src in frames.items():
        png = os.path.join(out_dir, f"frame_{k:06d}.png")
        pngs.append(png)
        sig = signature(src)
        if force or not os.path.exists(png) or doc["frames"].get(os.path.basename(png)) != sig:
            todo.append((png, src, sig))
    # images this folder holds for frames the source no longer has (a shorter
    # re-simulation) are removed: the folder and the movie hold the source's frames
    keep = {f"frame_{k:06d}.png" for k in (frames if have is None else have)}
    for name in sorted(os.listdir(out_dir)):
        if PNG_RE.match(name) and name not in keep:
            os.remove(os.path.join(out_dir, name))
    for name in set(doc["frames"]) - keep:
        del doc["frames"][name]
    return RenderPlan(out_dir=out_dir, settings=settings, camera=camera, key=key, doc=doc,
                      todo=todo, pngs=pngs, force=force)


def render_frames(settings, camera, key, items, load, force=False, done=None, canvas=None):
    """Draw and write the images ``items`` [(png, source, signature)] with one canvas
    (``canvas``, kept open, or one made here for them); an image whose stamp says it was
    drawn from the same source and settings is kept unless ``force``. ``done(png,
    signature, wrote)`` after each, in order, once its PNG is on disk. Runs in the
    process that renders (the caller's, or a Dask worker's).

    Two threads beside the drawing one: the next frame's input is read while this one is
    drawn, and each PNG is encoded and written while the next is drawn (VTK, numpy's
    file reads and PNG's zlib release the GIL)."""
    from concurrent.futures import ThreadPoolExecutor

    from .offscreen import configure

    jobs = []
    for png, src, sig in items:
        stamp = json.dumps([key, sig], sort_keys=True)
        jobs.append((png, src, sig, stamp, force or png_stamp(png) != stamp))
    sources = iter([j[1] for j in jobs if j[4]])
    own = canvas is None
    pending = []  # [(write future or None, png, signature, wrote)] in order

    def settle(wait):
        while pending and (wait or pending[0][0] is None or pending[0][0].done()):
            fut, png, sig, wrote = pending.pop(0)
            if fut is not None:
                fut.result()
            if done:
                done(png, sig, wrote)

    try:
        with ThreadPoolExecutor(max_workers=2, thread_name_prefix="render-io") as io:
            first = next(sources, None)
            ahead = None if first is None else io.submit(load, first)
            for png, src, sig, stamp, wrote in jobs:
                fut = None
                if wrote:
                    parts = ahead.result()
                    following = next(sources, None)
                    ahead = None if following is None else io.submit(load, following)
                    if canvas is None:
                        configure()
                        canvas = Canvas(settings, camera, key["extent"])
                    canvas.draw(parts)
                    fut = io.submit(write_png, png, canvas.image(), stamp)
                pending.append((fut, png, sig, wrote))
                settle(wait=False)
            settle(wait=True)
    finally:
        if own and canvas is not None:
            canvas.close()


def finish_render(plan, movie=False, wrote=0):
    """After the plan's images are recorded in ``plan.doc`` (``wrote`` of them drawn):
    the movie if asked (rewritten when an image changed) and the manifest. Returns
    render_sequence's dict."""
    doc, pngs = plan.doc, plan.pngs
    movie_path, movie_written = None, False
    if movie:
        movie_path = os.path.join(plan.out_dir, MOVIE)
        if plan.force or wrote or not movie_up_to_date(plan):
            write_movie(movie_path, pngs, plan.settings.movie_fps)
            movie_written = True
            doc["movie"] = _movie_sources(plan)
    _save_manifest(plan.out_dir, doc)
    return {"written": wrote, "skipped": len(pngs) - wrote, "pngs": pngs,
            "movie": movie_path, "movie_written": movie_written}


def movie_up_to_date(plan):
    """Whether the plan's movie exists and holds its images as they are now (the
    manifest records the images' sources the movie was made from)."""
    msig = _movie_sources(plan)
    return (os.path.exists(os.path.join(plan.out_dir, MOVIE)) and None not in msig
            and plan.doc.get("movie") == msig)


def _movie_sources(plan):
    """The recorded source of each of the plan's images, in movie order."""
    return [plan.doc["frames"].get(os.path.basename(p)) for p in plan.pngs]


def render_sequence(frames, load, out_dir, settings, movie=False, force=False, progress=None,
                    signature=None, extent=None):
    """Shared loop: ``frames`` {k: source}, ``load(source)`` -> parts for Canvas.draw,
    ``signature(source)`` -> JSON-able identity of the input, ``extent`` (lo, hi) of the
    whole sequence for the camera fit. Returns dict(written, skipped, pngs, movie)."""
    plan = plan_render(frames, out_dir, settings, force=force, signature=signature,
                       extent=extent)
    return _draw_plan(plan, load, movie, progress)


def _draw_plan(plan, load, movie, progress):
    """Draw a plan's images here, recording each in the manifest as it is written."""
    count = [len(plan.pngs) - len(plan.todo), 0]
    if progress:
        progress(count[0], len(plan.pngs))

    def done(png, sig, wrote):
        plan.doc["frames"][os.path.basename(png)] = sig
        _save_manifest(plan.out_dir, plan.doc)
        count[0] += 1
        count[1] += int(wrote)
        if progress:
            progress(count[0], len(plan.pngs))

    render_frames(plan.settings, plan.camera, plan.key, plan.todo, load, force=plan.force,
                  done=done)
    return finish_render(plan, movie=movie, wrote=count[1])


def plan_meshes(mesh_dir, out_dir, force=False, frames=None, **options):
    """render_meshes' plan: the images of the meshes in ``mesh_dir`` (those of the frames
    ``frames`` selects: inputs.select_frames) that are missing or stale in ``out_dir``,
    the settings from the frame file the meshes came from, the camera fitted to the
    action (every chosen mesh's coherent extent, inputs.mesh_extents) and a floor that
    reaches every vertex. Returns a RenderPlan (draw its todo with mesh_loader)."""
    every = mesh_sequence(mesh_dir)
    chosen = select_frames(every, frames)
    source = source_of(next(iter(chosen.values())))
    settings = settings_for(source, **options)
    spacing = settings.particle_spacing
    old = load_manifest(out_dir).get("extents") or {}
    cache = dict(old.get("meshes", {})) if old.get("spacing") == spacing else {}
    paths = [p for paths in chosen.values() for p in paths]
    stats = mesh_extents(paths, spacing, cache)
    if not stats:
        raise RenderError(f"{mesh_dir}: every mesh is empty")
    if source is None or not os.path.exists(source):  # no scene: the data's own range
        settings = settings_for(source, data_temperature=temperature_span(paths, cache),
                                **options)
    names = {os.path.basename(p) for paths in every.values() for p in paths}
    cache = {n: v for n, v in sorted(cache.items()) if n in names}
    lo, hi = _bounds([fit for fit, _ in stats.values()])
    # the vertices lie about s/2 outside the particles: the action framed with a spacing
    # to spare around its particles
    pad = 0.5 * (spacing or 0.0)
    kept = {"spacing": spacing, "meshes": cache}
    if settings.see_through and settings.submerged is None:
        under = _submerged_sequence(chosen, settings, old.get("submerged"))
        kept["submerged"] = under
        settings = dataclasses.replace(settings, submerged=under[1])
    return plan_render(chosen, out_dir, settings, force=force, signature=file_signature,
                       extent=(lo - pad, hi + pad),
                       floor=_bounds([b for _, b in stats.values()]), have=every,
                       cache=kept)


SUBMERGED_SAMPLE = 8  # frames of a sequence looked at for a solid under a liquid


def _submerged_sequence(chosen, settings, cached=None):
    """[signature, bool]: whether a solid lies under a liquid's surface (canvas.submerged)
    in any of up to SUBMERGED_SAMPLE frames of ``chosen`` {k: mesh paths} spread evenly
    over it, the signature being those frames' files; ``cached`` (the manifest's, of an
    earlier plan) is returned when its signature matches."""
    from .canvas import submerged

    keys = list(chosen)
    picks = sorted({keys[int(i)] for i in np.linspace(0, len(keys) - 1,
                                                      min(SUBMERGED_SAMPLE, len(keys)))})
    sig = [file_signature(chosen[k]) for k in picks]
    if cached and cached[0] == sig:
        return cached
    load = mesh_loader(settings, None)
    return [sig, any(submerged(load(chosen[k])) for k in picks)]


def particle_pixels(settings, camera):
    """Diameter in pixels of a sphere 1.15 particle spacings wide (neighbours overlap a
    little, so a cut shows no gaps) at the focal distance (VTK's 30 degree vertical
    view), at least 1."""
    dist = float(np.linalg.norm(np.subtract(camera[0], camera[1])))
    spacing = 1.15 * (settings.particle_spacing or 0.0)
    half = np.tan(np.radians(VIEW_ANGLE / 2.0))
    return max(spacing * settings.resolution[1] / (2.0 * dist * half), 1.0)


def mesh_loader(settings, camera):
    """``load(paths)``: Canvas.draw's parts for one frame's mesh files, with the frame's
    particles from the frame file and frame the meshes' sidecars name (none when it
    cannot be read): with ``settings.clip`` those within one spacing behind the cut, and
    with ``settings.see_through``, where one surface holds liquid and solid (no
    ``_solid`` mesh), the solid particles inside it (buried_solids), which the canvas
    draws when they lie under the liquid."""
    # without a camera (the plan deciding settings.submerged) the particles' size is moot
    size = 1.0 if camera is None else particle_pixels(settings, camera)
    spacing = settings.particle_spacing

    def load(paths):
        parts = [read_mesh(p) + ("mesh",) for p in paths]
        union = not any(os.path.basename(p).split(".")[0].endswith("_solid") for p in paths)
        look = settings.see_through and union and _has_liquid(parts)
        if not spacing or not (settings.clip or look):
            return parts
        got = _particles_of(paths)
        if got is None:
            return parts
        pts, data = got
        if settings.clip:
            parts.append((pts, None, dict(data, size=size, slab=spacing), "points"))
        if look:
            b = buried_solids(pts, data["phase"], parts, spacing)
            if b.any():
                parts.append((pts[b], None, dict({n: a[b] for n, a in data.items()},
                                                 size=size, buried=True), "points"))
        return parts

    return load


def _has_liquid(parts):
    return any(np.isin(np.asarray(d.get("phase", ())), (Phase.LIQUID, Phase.BOUNDARY)).any()
               for _, _, d, _ in parts)


def buried_solids(points, phase, parts, spacing):
    """(N,) bool: the solid particles (elastic, rigid) of ``points`` farther than one
    ``spacing`` from every vertex of the mesh ``parts``: inside a surface, which (one
    surface of liquid and solid being their union) shows nothing of them."""
    solid = np.isin(phase, (Phase.ELASTIC, Phase.RIGID))
    verts = [np.asarray(p, dtype=float) for p, _, _, kind in parts if kind == "mesh" and len(p)]
    if not solid.any() or not verts:
        return np.zeros(len(points), dtype=bool)
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(np.concatenate(verts)).query(points[solid], distance_upper_bound=spacing)
    out = np.zeros(len(points), dtype=bool)
    out[np.flatnonzero(solid)[~np.isfinite(dist)]] = True
    return out


def _particles_of(paths):
    """The frame's particles (frame_particles) the meshes' sidecars name, or None."""
    from ..io.frames import FormatError

    src, frame = source_and_frame(paths)
    if src is None or frame is None:
        return None
    try:
        return frame_particles(src, frame)
    except (FormatError, OSError, KeyError):
        return None


def render_meshes(mesh_dir, out_dir, movie=False, force=False, progress=None, frames=None,
                  **options):
    """PNG per frame of the meshes in ``mesh_dir`` (liquid and solid parts together).

    ``frames``: which (``--frames`` text, inputs.select_frames; None: all). ``options``:
    settings_for's (color_by, resolution, shadows, clip, colormap, temperature_range,
    camera, azimuth, elevation, distance, camera_position, focal_point, fps,
    see_through; None: the scene's, from the frame file the meshes came from, else the
    defaults).
    """
    plan = plan_meshes(mesh_dir, out_dir, force=force, frames=frames, **options)
    return _draw_plan(plan, mesh_loader(plan.settings, plan.camera), movie, progress)


def render_particles(frames_path, out_dir, movie=False, force=False, progress=None,
                     frames=None, **options):
    """PNG per frame of a frame file's particles drawn as spheres of the particle spacing
    (with ``clip``, those behind the cut); ``frames`` as render_meshes'."""
    from ..io.frames import FormatError, check_frame, check_positions, frame_names, open_frames

    try:
        f = open_frames(frames_path)
    except FormatError as e:
        raise RenderError(str(e)) from None
    settings = settings_for(frames_path, **options)
    cell = CELL * (settings.particle_spacing or 0.0)
    with f:
        names, bad = {}, []
        for n in frame_names(f):
            try:
                check_frame(f, int(n))
                names[int(n)] = int(n)
            except FormatError as e:  # a damaged frame: named, skipped
                bad.append(f"{frames_path}: {e}")
        chosen = dict(select_frames(names, frames) if names else names)
        fits, bounds = [], []
        for k in list(chosen):
            g = f["frames"][f"{k:06d}"]
            pts = g["position"][()]
            try:
                check_positions(k, pts)
            except FormatError as e:  # named, skipped, as a frame lacking a dataset
                bad.append(f"{frames_path}: {e}")
                del chosen[k], names[k]
                continue
            pts = pts[g["phase"][()] != Phase.WAITING]
            if len(pts):
                fits.append(coherent_extent(pts, cell or float(np.ptp(pts, axis=0).max())))
                bounds.append((pts.min(axis=0), pts.max(axis=0)))
        stamp = [os.path.getsize(frames_path), os.stat(frames_path).st_mtime_ns]
    if not fits:
        raise RenderError(f"{frames_path}: no frame with particles to draw")
    pad = 0.5 * (settings.particle_spacing or 0.0)  # the spheres' radius
    lo, hi = _bounds(fits)
    plan = plan_render(chosen, out_dir, settings, force=force,
                       signature=lambda k: stamp + [k], extent=(lo - pad, hi + pad),
                       floor=_bounds(bounds), have=names)
    size = particle_pixels(settings, plan.camera)

    def load(k):
        pts, data = frame_particles(frames_path, k)
        data["size"] = size
        return [(pts, None, data, "points")]

    r = _draw_plan(plan, load, movie, progress)
    r["bad"] = bad
    return r
