"""Reconstruct the surfaces of a frame file: the library function behind the CLI."""

import hashlib
import json
import os
import re
from dataclasses import dataclass

import numpy as np

from ..extent import extent_of
from ..io.frames import (FormatError, check_frame, check_positions, frame_names, open_frames,
                         parse_frames, read_frame)
from ..io.meshes import DEFAULT_FORMAT, FORMATS, mesh_name, write_mesh, write_series
from ..phases import Phase
from ..threads import limit_numba_threads
from .mesh import SurfaceParams, reconstruct


# --by phase: which particle phases (frames.py codes) form each surface. Phase 3 in a
# frame is fluid that left an open tank and lies fixed on the ground: it is liquid.
# Phase 4 (waiting in an emitter, not yet in the scene) is never part of a surface.
PARTS = {None: (("", (Phase.LIQUID, Phase.ELASTIC, Phase.RIGID, Phase.BOUNDARY)),),
         "phase": (("_liquid", (Phase.LIQUID, Phase.BOUNDARY)),
                   ("_solid", (Phase.ELASTIC, Phase.RIGID)))}


def parse_formats(fmt):
    """The mesh formats of a ``--format`` text: one of io.meshes.FORMATS or several,
    comma-separated ('vtu,ply': VTU for ParaView and PLY for Blender, side by side), and
    'usd' among them: a surface.usdc built from the per-frame meshes (io.usd.mesh_formats:
    a MeshFormats, vtu added when no other format keeps the attributes)."""
    from ..io.usd import mesh_formats

    formats = tuple(f.strip() for f in str(fmt).split(","))
    bad = [f for f in formats if f not in FORMATS and f != "usd"]
    if bad or len(set(formats)) != len(formats):
        raise FormatError(f"--format {fmt}: expected one of {', '.join(FORMATS)} or several "
                          f"of them, comma-separated, each once (e.g. ply,vtu)")
    return mesh_formats(formats)


def _parts(by):
    """The parts of ``by`` (PARTS): FormatError for any other than None and 'phase'."""
    if by not in PARTS:
        raise FormatError(f"--by {by}: expected 'phase' or nothing")
    return PARTS[by]


def surface_params(spacing, **params):
    """SurfaceParams.from_spacing(spacing, **params) (reconstruct_file's parameter
    keywords, None: the default); FormatError 'surface parameters: ...' for a value it
    refuses."""
    try:
        return SurfaceParams.from_spacing(spacing, **params)
    except ValueError as e:
        raise FormatError(f"surface parameters: {e}") from None


def check_surface(spacing, fmt=DEFAULT_FORMAT, by=None, materials=None, **params):
    """Check reconstruct_file's keywords (``workers`` and ``progress`` aside) for frames of
    particle spacing ``spacing`` before any frame file exists: a batch does, before it
    simulates. FormatError (one line) for a format, ``by`` or surface parameter that
    plan_reconstruct would refuse (``materials`` needs the frame file: not checked)."""
    parse_formats(fmt)
    _parts(by)
    surface_params(spacing, **params)


def reconstruct_file(frames_path, out_dir, fmt=DEFAULT_FORMAT, frames=None, force=False,
                     correction=True, influence_radius=None, radius=None,
                     liquid_influence_radius=None, liquid_radius=None,
                     grid_spacing=None, by=None, smooth_iterations=0, decimate=0.0,
                     materials=None, iso=None, workers=1, progress=None, spacing=None,
                     up=None):
    """Write one mesh per selected frame of ``frames_path`` into ``out_dir``.

    Parameters
    ----------
    frames_path : path of a sphpipe frame file (HDF5), or other tools' particle files
        (sources.is_particle_source: a VTK, VTU, PLY, XYZ or BGEO file, a glob pattern or
        a folder of them; file k of the sequence is frame k).
    out_dir : folder for the meshes, created if missing.
    fmt : one of io.meshes.FORMATS, or several comma-separated (parse_formats): each
        frame's mesh is written in each, with a ``.series`` per format; default
        io.meshes.DEFAULT_FORMAT, 'vtu'.
    frames : slice text ('10:50:2'), a frame number, or None for all.
    force : rewrite meshes that exist with the same parameters and frame content.
    correction, influence_radius, radius, liquid_influence_radius, liquid_radius,
    grid_spacing, smooth_iterations, decimate, iso :
        SurfaceParams (None: the default from the file's particle spacing; iso's is 0).
    by : None (one surface) or 'phase' (a liquid and a solid surface per frame, files
        ``frame_NNNNNN_liquid`` / ``_solid`` with a ``.series`` each).
    materials : None (every particle) or material names, a list or comma-separated text:
        only their particles are reconstructed (the frame file's ``material_names``).
    workers : frames reconstructed at once, each in its own process (>= 1).
    progress : callable(done, total) or None.
    spacing : the particle spacing (m) of other tools' particle files, required for them;
        refused for a frame file, which has its own.

    Meshes an earlier reconstruct left in ``out_dir`` for frames this file does not have
    (a shorter re-simulation) are removed, with their sidecars.

    A damaged frame (a dataset missing or unreadable) is skipped and named in ``bad``;
    the other frames are still written.

    Returns a dict: written, skipped, removed (mesh files), bad (one line per damaged
    frame), files, params.
    """
    if workers < 1:
        raise FormatError(f"--workers {workers}: expected 1 or more")
    plan = plan_reconstruct(frames_path, out_dir, fmt=fmt, frames=frames, force=force,
                            correction=correction, influence_radius=influence_radius,
                            radius=radius, liquid_influence_radius=liquid_influence_radius,
                            liquid_radius=liquid_radius, grid_spacing=grid_spacing, by=by,
                            smooth_iterations=smooth_iterations, decimate=decimate,
                            materials=materials, iso=iso, spacing=spacing, up=up)
    total = len(plan.chosen)
    count = dict(done=plan.skipped, written=0)
    if progress:
        progress(count["done"], total)

    def settle(result):
        """One frame's reconstruction is over: ``result()`` returns, or raises what it
        raised."""
        try:
            result()
            count["written"] += 1
        except FormatError as e:
            plan.bad.append(f"{frames_path}: {e}")
        count["done"] += 1
        if progress:
            progress(count["done"], total)

    if workers == 1 or len(plan.todo) <= 1:
        for k, digest in plan.todo:
            settle(lambda: reconstruct_frame(plan.job, k, digest, force=True))
    else:
        import concurrent.futures as cf
        import multiprocessing as mp

        threads = max(1, (os.cpu_count() or 1) // workers)
        # spawn: Numba's thread pool does not survive a fork
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                    initializer=limit_numba_threads, initargs=(threads,)) as pool:
            futures = [pool.submit(reconstruct_frame, plan.job, k, digest, True)
                       for k, digest in plan.todo]
            for fut in cf.as_completed(futures):
                settle(fut.result)
    return finish_reconstruct(plan, count["written"])


@dataclass
class ReconstructPlan:
    """What a reconstruction of one frame file has to do: ``job`` (what reconstruct_frame
    needs, picklable), ``todo`` [(frame, content digest)], ``chosen`` frames, how many
    are ``skipped`` as up to date, ``bad`` (a line per damaged frame), and the series
    entries that finish_reconstruct writes."""

    job: dict
    todo: list
    chosen: list
    skipped: int
    bad: list
    entries: dict
    series: dict
    count: int


def plan_reconstruct(frames_path, out_dir, fmt=DEFAULT_FORMAT, frames=None, force=False,
                     correction=True, influence_radius=None, radius=None, grid_spacing=None,
                     by=None, smooth_iterations=0, decimate=0.0, liquid_influence_radius=None,
                     liquid_radius=None, materials=None, iso=None, spacing=None, up=None):
    """The frames of ``frames_path`` whose meshes in ``out_dir`` are missing or stale
    (reconstruct_file's arguments); creates ``out_dir``. Returns a ReconstructPlan."""
    from .sources import is_particle_source, plan_particles

    formats = parse_formats(fmt)
    _parts(by)
    if is_particle_source(frames_path):
        return plan_particles(frames_path, out_dir, formats, frames, force, by, spacing, dict(
            correction=correction, influence_radius=influence_radius, radius=radius,
            liquid_influence_radius=liquid_influence_radius, liquid_radius=liquid_radius,
            grid_spacing=grid_spacing, smooth_iterations=smooth_iterations,
            decimate=decimate, iso=iso), materials, up=up)
    if up is not None:
        raise FormatError(f"{frames_path}: --up is for other tools' particle files; a frame "
                          f"file is z-up")
    if spacing is not None:
        raise FormatError(f"{frames_path}: --spacing is for other tools' particle files; a "
                          f"frame file has its own particle_spacing")
    with open_frames(frames_path, needs=("frames",)) as f:
        names = frame_names(f)
        spacing = float(f.attrs["particle_spacing"])
        try:
            params = surface_params(
                spacing, correction=correction, influence_radius=influence_radius,
                radius=radius, liquid_influence_radius=liquid_influence_radius,
                liquid_radius=liquid_radius, grid_spacing=grid_spacing,
                smooth_iterations=smooth_iterations, decimate=decimate, iso=iso)
        except FormatError as e:
            raise FormatError(f"{frames_path}: {e}") from None
        # the frame file relative to the meshes: a run folder moved or copied as a whole
        # still names its own frame file (render reads the scene's settings from it)
        source = os.path.relpath(os.path.abspath(str(frames_path)), os.path.abspath(str(out_dir)))
        picked = _material_ids(f, materials, frames_path)
        meta = {"source": source, "params": params.as_dict(),
                "by": by}
        if picked is not None:
            meta["materials"] = picked[1]
        chosen = parse_frames(frames, len(names))
        os.makedirs(out_dir, exist_ok=True)
        outputs = _outputs(formats, by)
        series = {o: os.path.join(out_dir, f"surface{o[0]}.{o[1]}.series") for o in outputs}
        entries = {tag: dict(_read_series(path)) for tag, path in series.items()}
        todo, skipped, bad = [], 0, []
        for k in chosen:
            try:
                check_frame(f, k, needs=READS)
                g = f["frames"][f"{k:06d}"]
                t = float(g.attrs["time"])
                position = g["position"][()]
                # here, not only in reconstruct_frame: a mesh an earlier version made of
                # the damaged frame would be taken as up to date
                check_positions(k, position)
                # the frame's content, so that a re-simulated file is not taken as up to date
                digest = hashlib.blake2b(position.tobytes(), digest_size=16).hexdigest()
            except (FormatError, OSError) as e:
                bad.append(f"{frames_path}: {e}" if isinstance(e, FormatError)
                           else f"{frames_path}: frame {k}: unreadable")
                continue
            for tag, f_ in outputs:
                entries[tag, f_][mesh_name(k, f_, tag)] = t
            if not force and _frame_up_to_date(out_dir, formats, by, k, meta, digest):
                skipped += 1
            else:
                todo.append((k, digest))
    job = dict(frames_path=str(frames_path), out_dir=str(out_dir), formats=formats, params=params,
               by=by, meta=meta, materials=None if picked is None else picked[0])
    return ReconstructPlan(job=job, todo=todo, chosen=chosen, skipped=skipped, bad=bad,
                           entries=entries, series=series, count=len(names))


def _material_ids(f, materials, frames_path):
    """(ids, names) of the ``materials`` asked for (a list or comma-separated names) among
    the frame file's ``material_names``, or None for every particle. FormatError naming
    the known names for one that is not there."""
    if materials is None:
        return None
    if isinstance(materials, str):
        materials = [m.strip() for m in materials.split(",")]
    known = [str(n.decode() if isinstance(n, bytes) else n) for n in f.attrs["material_names"]]
    wanted = list(dict.fromkeys(materials))
    missing = [m for m in wanted if m not in known]
    if missing or not wanted:
        raise FormatError(f"{frames_path}: --materials {','.join(materials)}: expected names "
                          f"of the scene's materials ({', '.join(known)})")
    return [known.index(m) for m in wanted], wanted


def finish_reconstruct(plan, written):
    """After the plan's frames are done (``written`` of them): remove meshes of frames
    the file no longer has and write the ``.series`` indexes. Returns reconstruct_file's
    dict."""
    out_dir, formats, by = plan.job["out_dir"], plan.job["formats"], plan.job["by"]
    outputs = _outputs(formats, by)
    removed = _remove_stale(out_dir, plan.count)
    current = {mesh_name(k, f, tag) for k in range(plan.count) for tag, f in outputs}
    for tag, path in plan.series.items():
        # keep meshes of earlier calls (other --frames) that still exist for frames this
        # file has; list them in time order
        listed = sorted(((n, t) for n, t in plan.entries[tag].items()
                         if n in current and os.path.exists(os.path.join(out_dir, n))
                         and not _empty(os.path.join(out_dir, n))),
                        key=lambda e: (e[1], e[0]))
        write_series(path, listed)
    usd = None
    if getattr(formats, "usd", False):  # surface.usdc from the meshes (io.usd)
        from ..io.usd import SURFACE_NAME, update_surface_usd

        update_surface_usd(out_dir, [tag for tag, _ in PARTS[by]], formats.source, plan.count,
                           plan.job["frames_path"])
        usd = os.path.join(out_dir, SURFACE_NAME)
    parts = len(PARTS[by])
    return {"written": written * parts, "skipped": plan.skipped * parts, "removed": removed,
            "bad": sorted(plan.bad), "usd": usd,
            "files": [mesh_name(k, f, tag) for k in plan.chosen for tag, f in outputs],
            "params": plan.job["params"].as_dict()}


_MESH = re.compile(r"^frame_(\d{6,})(_liquid|_solid)?\.\w+$")


def _remove_stale(out_dir, count):
    """Delete the meshes (and sidecars) that ``sphpipe reconstruct`` wrote into
    ``out_dir`` for frame numbers >= ``count`` (the frame file has no such frames; a mesh
    without a sidecar is not ours and stays); returns how many meshes.
    The sidecar's source is not compared: a run folder that was moved or copied names
    its old path."""
    removed = 0
    for n in sorted(os.listdir(out_dir)):
        m = _MESH.match(n)
        if not m or int(m.group(1)) < count:
            continue
        path = os.path.join(out_dir, n)
        try:
            with open(f"{path}.json") as fh:
                if "params" not in json.load(fh):
                    continue
        except (OSError, ValueError, TypeError):
            continue  # not ours (no sidecar): left alone
        for p in (path, f"{path}.json"):
            if os.path.exists(p):
                os.remove(p)
        removed += 1
    return removed


def _empty(path):
    """Whether the mesh ``path`` has no vertex (its sidecar says so): a frame with no
    particle of that part. The file stays (render draws the frame without it), but the
    series leaves it out, so ParaView never opens an empty mesh."""
    try:
        with open(f"{path}.json") as fh:
            return json.load(fh).get("vertices", 1) == 0
    except (OSError, ValueError, AttributeError):
        return False


def _up_to_date(path, meta, digest):
    side = f"{path}.json"
    if not (os.path.exists(path) and os.path.exists(side)):
        return False
    try:
        with open(side) as fh:
            old = json.load(fh)
    except (OSError, ValueError):
        return False
    if not isinstance(old, dict):  # a damaged sidecar: the mesh is made again, and it
        return False               # rewritten
    return (old.get("params") == meta["params"] and old.get("by") == meta["by"]
            and old.get("materials") == meta.get("materials") and old.get("positions") == digest)


def _outputs(formats, by):
    """[(tag, format)]: every mesh file a frame gets (a part of ``by`` in a format)."""
    return [(tag, f) for tag, _ in PARTS[by] for f in formats]


def _frame_up_to_date(out_dir, formats, by, k, meta, digest):
    return all(_up_to_date(os.path.join(out_dir, mesh_name(k, f, tag)), meta, digest)
               for tag, f in _outputs(formats, by))


def reconstruct_frame(job, k, digest, force=False):
    """Reconstruct and write frame ``k`` (every part of it), unless its meshes are up to
    date and not ``force``; returns whether it wrote. Runs in a worker process (a local
    one or a Dask worker): a task that is run again (its worker died after writing) finds
    its meshes and writes nothing."""
    if not force and _frame_up_to_date(job["out_dir"], job["formats"], job["by"], k, job["meta"],
                                       digest):
        return False
    chosen, named = None, {}
    if job.get("particle_files"):  # another tool's particle file (sources.py)
        from .sources import frame_data

        data = frame_data(job["particle_files"][k], up=job.get("up", "z"))
        named = {"particle_file": job["particle_names"][k]}
    else:
        with open_frames(job["frames_path"], needs=("frames",)) as f:
            data = read_frame(f, k, needs=READS)
            if job.get("materials") is not None:  # a particle's material does not change
                chosen = np.isin(f["particles"]["material"][()], job["materials"])
    pos = data["position"].astype(np.float64)
    attrs = data.get("attributes") or {n: data[n] for n in READS if n != "position"}
    for tag, phases in PARTS[job["by"]]:
        keep = np.isin(data["phase"], phases)
        if chosen is not None:
            keep &= chosen
        mesh = reconstruct(pos[keep], job["params"], {n: a[keep] for n, a in attrs.items()})
        side = dict(job["meta"], **named, frame=k, time=float(data.get("time", k)),
                    positions=digest,
                    part=tag.strip("_") or "all", vertices=int(len(mesh.vertices)),
                    bounds=_bounds(mesh.vertices), extent=_extent(pos[keep]))
        for f in job["formats"]:
            write_mesh(os.path.join(job["out_dir"], mesh_name(k, f, tag)), mesh, f,
                       metadata=side)
    return True


# the frame datasets reconstruct reads (check_frame's needs): the positions and phases,
# and the attributes carried onto the vertices; the others (strain, pressure, ...) and
# /boundary may be missing
READS = ("position", "temperature", "phase", "object_id", "velocity")


def _bounds(vertices):
    """[[min x, y, z], [max x, y, z]] of a mesh's vertices (None for an empty mesh): the
    renderer fits its camera to them without reading every mesh."""
    v = np.asarray(vertices, dtype=np.float64)
    return [v.min(axis=0).tolist(), v.max(axis=0).tolist()] if len(v) else None


def _extent(positions):
    """The bulk of a mesh's particles (extent.extent_of: without a few drops of spray) as
    [[lo], [hi]], None without particles: the renderer frames the action."""
    if len(positions) == 0:
        return None
    lo, hi = extent_of(positions)
    return [lo.tolist(), hi.tolist()]


def _read_series(path):
    try:
        with open(path) as fh:
            doc = json.load(fh)
        return [(e["name"], float(e["time"])) for e in doc.get("files", [])]
    except (OSError, ValueError, KeyError, TypeError):
        return []
