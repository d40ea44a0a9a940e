"""What a render reads: the mesh folder's sequence, the frames chosen, each mesh's extent
(camera.coherent_extent, cached in the output folder's manifest) and the frame file's
particles. No PyVista here."""

import json
import os
import re

import numpy as np

from ..io.meshes import FORMATS
from ..phases import Phase
from .camera import coherent_extent
from .settings import RenderError

MESH_RE = re.compile(r"^frame_(\d{6,})(_liquid|_solid)?\.(\w+)$")
SAME_RUN = 60.0  # s: meshes of two formats written this close together are one run's
CELL = 2.0  # the fit's cluster cells, in particle spacings (camera.coherent_extent)


def mesh_sequence(mesh_dir):
    """{frame: [mesh paths]} of one format's meshes in the folder: of the formats written
    last (their newest file within SAME_RUN seconds of the folder's newest mesh: one
    reconstruct writes all of its formats), the first in FORMATS. So a folder holding an
    earlier run's VTUs and this run's PLYs (``--format ply``) draws the PLYs."""
    if not os.path.isdir(mesh_dir):
        raise RenderError(f"{mesh_dir}: no such folder")
    by_format = {}
    for n in sorted(os.listdir(mesh_dir)):
        m = MESH_RE.match(n)
        if m and m.group(3) in FORMATS:
            by_format.setdefault(m.group(3), {}).setdefault(int(m.group(1)), []).append(
                os.path.join(mesh_dir, n))
    if not by_format:
        raise RenderError(f"{mesh_dir}: no frame_NNNNNN meshes in it (run sphpipe reconstruct)")

    def newest(frames):
        return max(os.path.getmtime(p) for paths in frames.values() for p in paths)

    latest = {fmt: newest(frames) for fmt, frames in by_format.items()}
    last = max(latest.values())
    fmt = next(f for f in FORMATS if f in latest and latest[f] >= last - SAME_RUN)
    return dict(sorted(by_format[fmt].items()))


def select_frames(frames, spec):
    """The items of ``frames`` {frame number: source} that ``spec`` (``--frames``: a slice
    of frame numbers, START:STOP:STEP, or one number, as io.frames.parse_frames reads
    it; None: all) selects; RenderError when it selects none of them."""
    if spec is None:
        return frames
    from ..io.frames import FormatError, parse_frames

    have = sorted(frames)
    try:
        chosen = set(parse_frames(spec, have[-1] + 1))
    except FormatError as e:
        raise RenderError(str(e).replace("the file has", "there are")) from None
    out = {k: v for k, v in frames.items() if k in chosen}
    if not out:
        raise RenderError(f"--frames {spec}: selects none of the {len(have)} frames here "
                          f"({have[0]}..{have[-1]})")
    return out


def source_of(mesh_paths):
    """The frame file named by the meshes' sidecars (relative to the mesh's folder, or
    absolute in sidecars of older versions), or None."""
    return source_and_frame(mesh_paths)[0]


def source_and_frame(mesh_paths):
    """(frame file, frame number or None) from the first sidecar that names a source;
    (None, None) without one (another tool's meshes have none). RenderError naming the
    sidecar when one is there but damaged: drawn without it, the frame would silently
    lose the scene's look (its colours, the cut-away's particles)."""
    for p in mesh_paths:
        side = f"{p}.json"
        try:
            with open(side) as fh:
                doc = json.load(fh)
        except FileNotFoundError:
            continue
        except OSError as e:
            raise RenderError(f"{side}: cannot read the mesh sidecar "
                              f"({e.strerror or e})") from None
        except ValueError as e:  # UnicodeDecodeError is one
            why = " ".join(str(e).split())[:120]
            raise RenderError(f"{side}: damaged mesh sidecar (not JSON: {why}); `sphpipe "
                              "reconstruct` writes it again") from None
        src = doc.get("source") if isinstance(doc, dict) else None
        if not isinstance(doc, dict) or not isinstance(src, (str, type(None))):
            raise RenderError(f"{side}: damaged mesh sidecar (expected a JSON object whose "
                              "source names the frame file); `sphpipe reconstruct` writes it "
                              "again")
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


def mesh_extents(paths, spacing, cache=None):
    """{path: (fit (lo, hi), bounds (lo, hi))} of non-empty meshes ``paths``: ``fit`` the
    extent of the largest connected clusters of the mesh's vertices that hold 99 % of them
    (camera.coherent_extent, cells CELL particle spacings wide), ``bounds`` all of them.
    ``spacing`` None: twice the mesh's median edge length (marching cubes' edges are
    about half a spacing). ``cache`` {name: [signature, fit, bounds, temperatures]}
    (JSON-able, updated here; temperatures: the mesh's (lowest, highest) vertex
    temperature or None, see temperature_span) spares reading meshes whose file has not
    changed."""
    cache = {} if cache is None else cache
    out = {}
    for p in paths:
        sig = file_signature([p])[0]
        name = os.path.basename(p)
        hit = cache.get(name)
        if hit is not None and hit[0] == sig and len(hit) == 4:
            if hit[1] is not None:
                out[p] = tuple(tuple(np.asarray(b, dtype=float) for b in box)
                               for box in hit[1:3])
            continue
        pts, faces, data = read_mesh(p)
        if len(pts) == 0:
            cache[name] = [sig, None, None, None]
            continue
        if spacing:
            cell = CELL * spacing
        elif len(faces):
            edges = np.linalg.norm(pts[faces[:, 0]] - pts[faces[:, 1]], axis=1)
            cell = CELL * 2.0 * float(np.median(edges))
        else:
            cell = float(np.ptp(pts, axis=0).max()) or 1.0
        fit = coherent_extent(pts, cell)
        bounds = (pts.min(axis=0), pts.max(axis=0))
        t = np.asarray(data.get("temperature", ()), dtype=float)
        t = t[np.isfinite(t)]
        span = [float(t.min()), float(t.max())] if len(t) else None
        cache[name] = [sig, [b.tolist() for b in fit], [b.tolist() for b in bounds], span]
        out[p] = (fit, bounds)
    return out


def temperature_span(paths, cache):
    """(lowest, highest) vertex temperature of the meshes ``paths`` from mesh_extents'
    ``cache`` (their own data: for meshes without a scene to give the colour range), or
    None when none has one."""
    spans = [cache[os.path.basename(p)][3] for p in paths]
    spans = [t for t in spans if t is not None]
    if not spans:
        return None
    return (min(t[0] for t in spans), max(t[1] for t in spans))


def frame_particles(frames_path, k):
    """(positions, {temperature, phase, object_id}) of frame ``k`` of a frame file,
    without the particles still waiting in an emitter (FormatError for a position that
    is not finite: io.frames.check_positions)."""
    from ..io.frames import check_positions, open_frames

    with open_frames(frames_path) as f:
        g = f["frames"][f"{k:06d}"]
        data = {n: g[n][()] for n in ("temperature", "phase", "object_id")}
        pts = g["position"][()].astype(float)
    check_positions(k, pts)
    shown = data["phase"] != Phase.WAITING
    return pts[shown], {n: a[shown] for n, a in data.items()}
