"""Render a mesh folder (or a frame file's particles) to PNGs and an MP4.

One canvas (canvas.py: the look) draws every frame from one camera fitted to the action
over the whole sequence (or the scene's camera). Images are written under a temporary
name and renamed; ``render.json`` in the output folder records the settings and each
image's source, so a second run redraws only what changed.
"""

import json
import os
import re
from dataclasses import dataclass

import numpy as np

from ..extent import extent_of
from ..io.atomic import atomic_path, write_text
from ..io.meshes import FORMATS
from ..phases import Phase
from .canvas import LOOK_VERSION, Canvas
from .settings import VIEW_ANGLE, RenderError, fit_camera, settings_for

MESH_RE = re.compile(r"^frame_(\d{6,})(_liquid|_solid)?\.(\w+)$")
PNG_RE = re.compile(r"^frame_\d{6,}\.png$")
MANIFEST = "render.json"
MOVIE = "movie.mp4"


# ----------------------------------------------------------------------------- inputs

def mesh_sequence(mesh_dir):
    """{frame: [mesh paths]} of the first format in FORMATS that has meshes in the folder."""
    if not os.path.isdir(mesh_dir):
        raise RenderError(f"{mesh_dir}: no such folder")
    names = os.listdir(mesh_dir)
    for fmt in FORMATS:
        frames = {}
        for n in sorted(names):
            m = MESH_RE.match(n)
            if m and m.group(3) == fmt:
                frames.setdefault(int(m.group(1)), []).append(os.path.join(mesh_dir, n))
        if frames:
            return dict(sorted(frames.items()))
    raise RenderError(f"{mesh_dir}: no frame_NNNNNN meshes in it (run sphpipe reconstruct)")


def source_of(mesh_paths):
    """The frame file named by the meshes' sidecars (relative to the mesh's folder, or
    absolute in sidecars of older versions), or None."""
    return _source_and_frame(mesh_paths)[0]


def _source_and_frame(mesh_paths):
    """(frame file, frame number or None) from the first sidecar that names a source;
    (None, None) without one."""
    for p in mesh_paths:
        try:
            with open(f"{p}.json") as fh:
                doc = json.load(fh)
            src = doc.get("source")
        except (OSError, ValueError, AttributeError):
            continue
        if src:
            frame = doc.get("frame")
            return (os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(p)), src)),
                    int(frame) if isinstance(frame, int) else None)
    return None, None


def read_mesh(path):
    """(points (V,3), faces (F,3), point_data) of a mesh file (io.meshes.read_mesh)."""
    from ..io.meshes import read_mesh as read

    try:
        return read(path)
    except (OSError, ValueError) as e:
        raise RenderError(f"{path}: cannot read mesh ({e})") from None


def file_signature(paths):
    """[[name, size, mtime_ns], ...] of the files ``paths``: the identity of a frame's
    input meshes in render.json (a changed mesh gets its image drawn again)."""
    return [[os.path.basename(p), os.path.getsize(p), os.stat(p).st_mtime_ns] for p in paths]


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
    """The folder's render.json ({} when there is none)."""
    try:
        with open(os.path.join(out_dir, MANIFEST)) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return {}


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


def plan_render(frames, out_dir, settings, force=False, signature=None, extent=None):
    """The frames of ``frames`` {k: source} whose images in ``out_dir`` are missing or
    stale (``signature(source)``: JSON-able identity of the input; ``extent`` (lo, hi) of
    the whole sequence for the camera fit). Removes images of frames the source no
    longer has. Returns a RenderPlan."""
    os.makedirs(out_dir, exist_ok=True)
    camera = settings.camera or fit_camera(extent, settings.resolution)
    doc = load_manifest(out_dir)
    key = dict(settings.as_dict(), camera=[list(c) for c in camera],
               extent=None if extent is None else [[float(v) for v in b] for b in extent],
               look=LOOK_VERSION)
    if doc.get("settings") != key:
        doc = {"settings": key, "frames": {}}
    todo, pngs = [], []
    for k, src in frames.items():
        png = os.path.join(out_dir, f"frame_{k:06d}.png")
        pngs.append(png)
        sig = signature(src)
        if force or not os.path.exists(png) or doc["frames"].get(os.path.basename(png)) != sig:
            todo.append((png, src, sig))
    # images this folder holds for frames the source no longer has (a shorter
    # re-simulation) are removed: the folder and the movie hold the source's frames
    keep = {os.path.basename(p) for p in pngs}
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


def plan_meshes(mesh_dir, out_dir, force=False, **options):
    """render_meshes' plan: the images of the meshes in ``mesh_dir`` that are missing or
    stale in ``out_dir``, the settings from the frame file the meshes came from, the camera
    fitted to the action (every mesh's extent). Returns a RenderPlan (draw its todo with
    mesh_loader)."""
    frames = mesh_sequence(mesh_dir)
    settings = settings_for(source_of(next(iter(frames.values()))), **options)
    boxes = [b for paths in frames.values() for b in map(mesh_extent, paths) if b is not None]
    if not boxes:
        raise RenderError(f"{mesh_dir}: every mesh is empty")
    lo, hi = _bounds(boxes)
    pad = settings.particle_spacing or 0.0  # the surface lies about s/2 outside the particles
    return plan_render(frames, out_dir, settings, force=force, signature=file_signature,
                       extent=(lo - pad, hi + pad))


def mesh_extent(path):
    """(lo, hi) of the bulk of a mesh's particles (extent_of), None when it has no vertex:
    from its sidecar when `sphpipe reconstruct` wrote one after the mesh (``extent``, or
    ``bounds`` from older versions), else the bounds of the mesh's vertices."""
    side = f"{path}.json"
    try:
        if os.stat(side).st_mtime_ns >= os.stat(path).st_mtime_ns:
            with open(side) as fh:
                doc = json.load(fh)
            for key in ("extent", "bounds"):
                if key in doc:
                    b = doc[key]
                    return None if b is None else (np.asarray(b[0], float),
                                                   np.asarray(b[1], float))
    except (OSError, ValueError, TypeError, KeyError, IndexError):
        pass
    pts = read_mesh(path)[0]  # a mesh of ours without sidecar, or of another tool
    return (pts.min(axis=0), pts.max(axis=0)) if len(pts) else None


def particle_pixels(settings, camera):
    """Diameter in pixels of a sphere 1.15 particle spacings wide (neighbours overlap a
    little, so a cut shows no gaps) at the focal distance (VTK's 30 degree vertical
    view), at least 1."""
    dist = float(np.linalg.norm(np.subtract(camera[0], camera[1])))
    spacing = 1.15 * (settings.particle_spacing or 0.0)
    half = np.tan(np.radians(VIEW_ANGLE / 2.0))
    return max(spacing * settings.resolution[1] / (2.0 * dist * half), 1.0)


def mesh_loader(settings, camera):
    """``load(paths)``: Canvas.draw's parts for one frame's mesh files, and with
    ``settings.clip`` the frame's particles within one spacing behind the cut (from the
    frame file and frame the meshes' sidecars name; none when it cannot be read)."""
    size = particle_pixels(settings, camera)

    def load(paths):
        parts = [read_mesh(p) + ("mesh",) for p in paths]
        if settings.clip and settings.particle_spacing:
            parts += _cut_particles(paths, size, settings.particle_spacing)
        return parts

    return load


def _cut_particles(paths, size, spacing):
    from ..io.frames import FormatError

    src, frame = _source_and_frame(paths)
    if src is None or frame is None:
        return []
    try:
        pts, data = _frame_particles(src, frame)
    except (FormatError, OSError, KeyError):
        return []
    data.update(size=size, slab=spacing)
    return [(pts, None, data, "points")]


def _frame_particles(frames_path, k):
    """(positions, {temperature, phase, object_id}) of frame ``k`` of a frame file,
    without the particles still waiting in an emitter."""
    from ..io.frames import open_frames

    with open_frames(frames_path) as f:
        g = f["frames"][f"{k:06d}"]
        data = {n: g[n][()] for n in ("temperature", "phase", "object_id")}
        pts = g["position"][()].astype(float)
    shown = data["phase"] != Phase.WAITING
    return pts[shown], {n: a[shown] for n, a in data.items()}


def render_meshes(mesh_dir, out_dir, movie=False, force=False, progress=None, **options):
    """PNG per frame of the meshes in ``mesh_dir`` (liquid and solid parts together).

    ``options``: color_by, resolution, shadows, clip, colormap, temperature_range (None:
    the scene's, from the frame file the meshes came from, else the defaults).
    """
    plan = plan_meshes(mesh_dir, out_dir, force=force, **options)
    return _draw_plan(plan, mesh_loader(plan.settings, plan.camera), movie, progress)


def render_particles(frames_path, out_dir, movie=False, force=False, progress=None, **options):
    """PNG per frame of a frame file's particles drawn as spheres of the particle spacing
    (with ``clip``, those behind the cut)."""
    from ..io.frames import FormatError, check_frame, frame_names, open_frames

    try:
        f = open_frames(frames_path)
    except FormatError as e:
        raise RenderError(str(e)) from None
    with f:
        names, bad = [], []
        for n in frame_names(f):
            try:
                check_frame(f, int(n))
                names.append(n)
            except FormatError as e:  # a damaged frame: named, skipped
                bad.append(f"{frames_path}: {e}")
        boxes = [extent_of(f["frames"][n]["position"][()]) for n in names
                 if len(f["frames"][n]["position"])]
        stamp = [os.path.getsize(frames_path), os.stat(frames_path).st_mtime_ns]
    settings = settings_for(frames_path, **options)
    if not boxes:
        raise RenderError(f"{frames_path}: no frame with particles to draw")
    camera = settings.camera or fit_camera(_bounds(boxes), settings.resolution)
    size = particle_pixels(settings, camera)

    def load(k):
        pts, data = _frame_particles(frames_path, k)
        data["size"] = size
        return [(pts, None, data, "points")]

    r = render_sequence({int(n): int(n) for n in names}, load, out_dir,
                        settings, movie=movie, force=force, progress=progress,
                        signature=lambda k: stamp + [k], extent=_bounds(boxes))
    r["bad"] = bad
    return r
