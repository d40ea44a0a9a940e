"""What a run did, read from its frame file (``sphpipe info``; io/frames.info calls it).

summarise(path) returns a JSON-serialisable dict (plain str, int, float, bool, None,
lists and dicts, no NaN) whose key names are part of the documented contract
(docs/frames.md, "`sphpipe info`"): the scene, the materials, the particle counts per
material and phase and the particles' bounds in the first and the last frame, the
container, the solver's figures over the run from the frame attributes sim/frame_stats.py
writes, the wall time (the frames' ``wall_seconds``) and whether the run is complete.
Frame attributes a file lacks (an older sphpipe wrote it) are None in the summary.
"""

import numpy as np

from ..phases import Phase
from .frames import (STAT_INTEGER, STAT_MAXIMA, STAT_MEANS, FormatError, check_positions,
                     frame_names, open_frames)

# phase names as the summary and `sphpipe info` show them, in code order
PHASES = tuple(p.name.lower() for p in Phase)  # liquid, elastic, rigid, boundary, waiting
# frame attributes averaged over the run, each frame weighted by its steps_in_frame
MEANS = STAT_MEANS
# frame attributes whose largest value over the run is kept
MAXIMA = {k: int if k in STAT_INTEGER else float for k in STAT_MAXIMA}


def _text(value):
    """An HDF5 string attribute as str (h5py gives str or bytes)."""
    return value.decode("utf-8") if isinstance(value, bytes) else str(value)


def _vector(value):
    return [float(v) for v in np.asarray(value, dtype=np.float64).reshape(-1)]


def _material_names(f):
    """Material names (root attribute material_names), extended with ``material K`` for
    any index /particles/material holds beyond them."""
    names = [_text(n) for n in f.attrs.get("material_names", [])]
    if "particles/material" in f:
        n = int(f["particles/material"][()].max(initial=-1)) + 1
        names += [f"material {k}" for k in range(len(names), n)]
    return names or ["all"]


def _frame(f, path, name, materials):
    """{"frame", "time", "counts": {material: {phase: n}}, "bounds": {"min", "max"} or None}
    of frame ``name``; the bounds are those of the particles in the scene (every phase but
    waiting)."""
    g = f["frames"][name]
    for key in ("phase", "position"):
        if key not in g:
            raise FormatError(f"{path}: damaged frame file: frame {int(name)} has no "
                              f"dataset {key}")
    phase, position = g["phase"][()], g["position"][()]
    if "particles/material" in f:
        material = f["particles/material"][()]
    else:
        material = np.zeros(len(phase), dtype=np.int32)
    if len(material) != len(phase) or position.shape != (len(phase), 3):
        raise FormatError(f"{path}: damaged frame file: frame {int(name)}'s phase, position "
                          f"and /particles/material differ in length")
    try:
        check_positions(int(name), position)  # NaN bounds would be no JSON
    except FormatError as e:
        raise FormatError(f"{path}: damaged frame file: {e}") from None
    counts = {m: {p: int(np.count_nonzero((material == i) & (phase == code)))
                  for code, p in enumerate(PHASES)}
              for i, m in enumerate(materials)}
    keep = phase != Phase.WAITING
    bounds = None
    if keep.any():
        bounds = {"min": _vector(position[keep].min(axis=0)),
                  "max": _vector(position[keep].max(axis=0))}
    time = g.attrs.get("time")
    return {"frame": int(name), "time": None if time is None else float(time),
            "counts": counts, "bounds": bounds}


def _weighted_mean(pairs):
    """Mean of the values of (value, weight) pairs, weighted; None without weight."""
    total = sum(w for _, w in pairs)
    return sum(v * w for v, w in pairs) / total if total > 0 else None


def _solver(frames):
    """The solver's figures over the run from the frames' attributes (a list of
    h5py attribute sets, in frame order)."""
    name = None
    steps_in_frame, bounds = [], {}
    means = {k: [] for k in MEANS}
    maxima = dict.fromkeys(MAXIMA)
    dts = []
    for a in frames:
        if "solver" in a and _text(a["solver"]):
            name = _text(a["solver"])
        n = int(a["steps_in_frame"]) if "steps_in_frame" in a else None
        if n is not None:
            steps_in_frame.append(n)
        w = 1 if n is None else n  # an older file: every frame alike
        if w <= 0:
            continue  # frame 0 (no step before it)
        if "dt_mean" in a:
            dts.append((float(a["dt_mean"]), w))
        bound = _text(a["step_bound"]) if "step_bound" in a else ""
        if bound:
            bounds[bound] = bounds.get(bound, 0) + 1
        for k in MEANS:
            if k in a:
                means[k].append((float(a[k]), w))
        for k, kind in MAXIMA.items():
            if k in a:
                v = kind(a[k])
                maxima[k] = v if maxima[k] is None else max(maxima[k], v)
    if frames and len(steps_in_frame) == len(frames):
        steps = sum(steps_in_frame)
    else:
        steps = int(frames[-1]["step"]) if frames and "step" in frames[-1] else None
    dt_mean = _weighted_mean(dts)
    if dt_mean is None and steps and "time" in frames[-1] and "time" in frames[0]:
        dt_mean = (float(frames[-1]["time"]) - float(frames[0]["time"])) / steps
    total = sum(bounds.values())
    shares = {b: c / total for b, c in sorted(bounds.items(), key=lambda bc: (-bc[1], bc[0]))}
    out = {"name": name, "steps": steps, "dt_mean": dt_mean, "step_bound": shares}
    out.update({k: _weighted_mean(v) for k, v in means.items()})
    out.update(maxima)
    return out


def summarise(path):
    """The summary of frame file ``path`` as a dict (keys: docs/frames.md); FormatError
    (one line naming the file) when it is not a readable frame file."""
    with open_frames(path) as f:
        a = f.attrs
        names = frame_names(f)
        materials = _material_names(f)
        attrs = [f["frames"][n].attrs for n in names]
        first = _frame(f, path, names[0], materials) if names else None
        last = _frame(f, path, names[-1], materials) if names else None
        walls = [float(at["wall_seconds"]) for at in attrs if "wall_seconds" in at]
        container = None
        if "container_min" in a and "container_max" in a:
            container = {"min": _vector(a["container_min"]), "max": _vector(a["container_max"])}
        scene_file = _text(a["scene_file"]) if "scene_file" in a else None
        return {
            "path": str(path),
            "scene": _text(a.get("scene_name", "")),
            "scene_file": scene_file,
            "sphpipe_version": _text(a.get("sphpipe_version", "")),
            "frames": len(names),
            "particles": int(f["particles/mass"].shape[0]),
            "boundary_particles": int(f["boundary/position"].shape[0]),
            "particle_spacing": float(a["particle_spacing"]),
            "time": (last["time"] or 0.0) if last else 0.0,
            "complete": bool(a.get("complete", False)),
            "materials": materials,
            "phases": list(PHASES),
            "container": container,
            "first": first,
            "last": last,
            "solver": _solver(attrs),
            "wall_seconds": sum(walls) if walls else None,
            "wall_seconds_frames": len(walls),
        }
