"""Reconstruct the surfaces of a frame file: the library function behind the CLI."""

import hashlib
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
            if len(parts) > 3:
                raise ValueError
            chosen = list(range(count))[slice(*parts)]
            if not chosen:
                raise FormatError(f"--frames {spec}: selects no frame (the file has frames "
                                  f"0..{count - 1})")
            return sorted(chosen)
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
        chosen = parse_frames(frames, len(names))
        os.makedirs(out_dir, exist_ok=True)
        written, skipped = 0, 0
        series_path = os.path.join(out_dir, f"surface.{fmt}.series")
        entries = dict(_read_series(series_path))
        for n, k in enumerate(chosen):
            name = mesh_name(k, fmt)
            path = os.path.join(out_dir, name)
            data = read_frame(f, k)
            entries[name] = data["time"]
            # the frame's content, so that a re-simulated file is not taken as up to date
            digest = hashlib.blake2b(data["position"].tobytes(), digest_size=16).hexdigest()
            side = f"{path}.json"
            if not force and os.path.exists(path) and os.path.exists(side):
                with open(side) as fh:
                    old = json.load(fh)
                if old.get("params") == meta["params"] and old.get("positions") == digest:
                    skipped += 1
                    if progress:
                        progress(n + 1, len(chosen))
                    continue
            mesh = reconstruct(data["position"].astype(np.float64), params,
                               {"temperature": data["temperature"], "phase": data["phase"],
                                "object_id": data["object_id"]})
            write_mesh(path, mesh, fmt, metadata=dict(meta, frame=k, time=float(data["time"]),
                                                      positions=digest))
            written += 1
            if progress:
                progress(n + 1, len(chosen))
    # keep meshes of earlier runs that still exist; list them in time order
    listed = sorted(((n, t) for n, t in entries.items()
                     if os.path.exists(os.path.join(out_dir, n))), key=lambda e: (e[1], e[0]))
    write_series(series_path, listed)
    return {"written": written, "skipped": skipped, "files": [mesh_name(k, fmt) for k in chosen],
            "params": params.as_dict()}


def _read_series(path):
    try:
        with open(path) as fh:
            doc = json.load(fh)
        return [(e["name"], float(e["time"])) for e in doc.get("files", [])]
    except (OSError, ValueError, KeyError, TypeError):
        return []
