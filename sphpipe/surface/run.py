"""Reconstruct the surfaces of a frame file: the library function behind the CLI."""

import dataclasses
import json
import os

import numpy as np

from ..io.frames import FormatError, frame_names, open_frames, read_frame
from ..io.meshes import FORMATS, mesh_name, write_mesh, write_series
from .mesh import SurfaceParams, reconstruct


def parse_frames(spec, count):
    """Frame indices from a slice text like '10:50:2', '5', ':' or None (all)."""
    if spec is None or spec.strip() in ("", ":"):
        return list(range(count))
    try:
        if ":" in spec:
            parts = [int(p) if p.strip() else None for p in spec.split(":")]
            return list(range(count))[slice(*parts)]
        k = int(spec)
    except ValueError:
        raise FormatError(f"--frames {spec}: expected START:STOP:STEP or a frame number") from None
    if not 0 <= k < count:
        raise FormatError(f"--frames {spec}: the file has frames 0..{count - 1}")
    return [k]


def reconstruct_file(frames_path, out_dir, fmt="ply", frames=None, force=False,
                     correction=True, influence_radius=None, radius=None,
                     grid_spacing=None, progress=None):
    """Write one mesh per selected frame of ``frames_path`` into ``out_dir``.

    Frames whose mesh exists with the same parameters are skipped unless ``force``.
    Returns a dict: written, skipped, files, params.
    """
    if fmt not in FORMATS:
        raise FormatError(f"--format {fmt}: expected one of {', '.join(FORMATS)}")
    with open_frames(frames_path) as f:
        names = frame_names(f)
        spacing = float(f.attrs["particle_spacing"])
        params = SurfaceParams.from_spacing(spacing, correction=correction,
                                            influence_radius=influence_radius, radius=radius,
                                            grid_spacing=grid_spacing)
        meta = {"source": os.path.abspath(str(frames_path)), "params": params.as_dict()}
        os.makedirs(out_dir, exist_ok=True)
        chosen = parse_frames(frames, len(names))
        written, skipped, entries = 0, 0, []
        for n, k in enumerate(chosen):
            name = mesh_name(k, fmt)
            path = os.path.join(out_dir, name)
            data = read_frame(f, k)
            entries.append((name, data["time"]))
            side = f"{path}.json"
            if not force and os.path.exists(path) and os.path.exists(side):
                with open(side) as fh:
                    old = json.load(fh)
                if old.get("params") == meta["params"] and old.get("source") == meta["source"]:
                    skipped += 1
                    if progress:
                        progress(n + 1, len(chosen))
                    continue
            mesh = reconstruct(data["position"].astype(np.float64), params,
                               {"temperature": data["temperature"], "phase": data["phase"],
                                "object_id": data["object_id"]})
            write_mesh(path, mesh, fmt, metadata=dict(meta, frame=k, time=float(data["time"])))
            written += 1
            if progress:
                progress(n + 1, len(chosen))
    write_series(os.path.join(out_dir, f"surface.{fmt}.series"), entries)
    return {"written": written, "skipped": skipped, "files": [e[0] for e in entries],
            "params": params.as_dict()}
