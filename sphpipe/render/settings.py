"""What a render needs to know besides the meshes: image settings and the scene's frame.

Read from the frame file a mesh folder came from (each mesh's ``.json`` sidecar names it):
the scene text stored in it (with the run's overrides) gives ``[render]``, the objects'
initial temperatures and the output rate; the root attributes give the container.
Command-line options override the scene's values. No PyVista here.
"""

import dataclasses
import json
import os
import tomllib

import h5py
import numpy as np
from pydantic import ValidationError

from ..scene.load import SceneError, apply_override
from ..scene.schema import Render, Scene


class RenderError(ValueError):
    """Bad render input or settings (str: one line for the user)."""


@dataclasses.dataclass(frozen=True)
class RenderSettings:
    """Everything that decides the pixels of a frame (all lengths in m, temperatures in K).

    resolution : (width, height) pixels, even.
    color_by : 'temperature', 'phase' or 'object'.
    colormap : matplotlib colormap name (temperature).
    temperature_range : (low, high) fixed colour range.
    camera : ((position), (focal point), (view up)), or None to fit to the sequence.
    shadows : bool.
    movie_fps : frames per second of the MP4.
    container : ((min), (max), open_top) of the tank drawn lightly, or None.
    particle_spacing : m, or None (used for the particle size in --particles images).
    """

    resolution: tuple = (1280, 720)
    color_by: str = "temperature"
    colormap: str = "coolwarm"
    temperature_range: tuple = (283.15, 303.15)
    camera: tuple | None = None
    shadows: bool = False
    movie_fps: float = 30.0
    container: tuple | None = None
    particle_spacing: float | None = None

    def as_dict(self):
        return json.loads(json.dumps(dataclasses.asdict(self)))


def scene_of(frames_path):
    """(Scene, root attrs dict) stored in a frame file, with its overrides applied."""
    try:
        with h5py.File(frames_path, "r") as f:
            attrs = {k: f.attrs[k] for k in f.attrs}
    except OSError as e:
        raise RenderError(f"{frames_path}: cannot read the frame file ({e})") from None
    text = str(attrs.get("scene", ""))
    try:
        data = tomllib.loads(text)
        for a in str(attrs.get("overrides", "")).splitlines():
            if a.strip():
                apply_override(data, a)
        return Scene.model_validate(data), attrs
    except (tomllib.TOMLDecodeError, SceneError, ValidationError) as e:
        raise RenderError(f"{frames_path}: the scene stored in it does not validate "
                          f"({str(e).splitlines()[0]})") from None


def _temperature_range(scene):
    temps = [o.temperature for o in scene.objects]
    lo, hi = min(temps), max(temps)
    mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo), 5.0)
    return (mid - half, mid + half)


def settings_for(frames_path=None, color_by=None, resolution=None, shadows=None,
                 colormap=None, temperature_range=None):
    """RenderSettings from the scene in ``frames_path`` (may be None) and CLI overrides."""
    r = Render()
    extra = {}
    if frames_path is not None and os.path.exists(frames_path):
        scene, attrs = scene_of(frames_path)
        r = scene.render
        cmin, cmax = attrs.get("container_min"), attrs.get("container_max")
        if cmin is not None and cmax is not None:
            extra["container"] = (tuple(map(float, cmin)), tuple(map(float, cmax)),
                                  bool(scene.container.open_top))
        extra["particle_spacing"] = float(attrs["particle_spacing"])
        extra["movie_fps"] = float(r.movie_fps or scene.simulation.fps)
        extra["temperature_range"] = tuple(r.temperature_range or _temperature_range(scene))
        extra["varied_temperature"] = (r.temperature_range is not None or len(
            {o.temperature for o in scene.objects}) > 1)
    elif r.movie_fps:
        extra["movie_fps"] = float(r.movie_fps)
    camera = None
    if r.camera_position is not None:
        focal = r.focal_point if r.focal_point is not None else (0.0, 0.0, 0.0)
        camera = (tuple(r.camera_position), tuple(focal), tuple(r.view_up))
    by = color_by or r.color_by
    if by == "auto":
        by = "temperature" if extra.get("varied_temperature") else "phase"
    extra.pop("varied_temperature", None)
    s = RenderSettings(resolution=tuple(resolution or r.resolution),
                       color_by=by, colormap=colormap or r.colormap,
                       shadows=r.shadows if shadows is None else bool(shadows), camera=camera,
                       **extra)
    if temperature_range is not None:
        s = dataclasses.replace(s, temperature_range=tuple(temperature_range))
    return validate(s)


def validate(s):
    w, h = s.resolution
    if not (16 <= w <= 8192 and 16 <= h <= 8192 and w % 2 == 0 and h % 2 == 0):
        raise RenderError(f"--resolution {w}x{h}: expected even sizes from 16 to 8192")
    if s.color_by not in ("temperature", "phase", "object"):
        raise RenderError(f"--color-by {s.color_by}: expected temperature, phase or object")
    lo, hi = s.temperature_range
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise RenderError(f"temperature range {lo}..{hi}: expected low < high")
    import matplotlib

    if s.colormap not in matplotlib.colormaps:
        raise RenderError(f"colormap {s.colormap!r}: not a matplotlib colormap name "
                          f"(e.g. coolwarm, inferno, viridis)")
    return s


def fit_camera(bounds, resolution, view_up=(0.0, 0.0, 1.0), direction=(0.35, -1.0, 0.55),
               view_angle=30.0):
    """Camera (position, focal point, view up) that shows the box ``bounds`` (lo, hi) whole.

    Looks at the box centre from ``direction`` (front, a little from the right and above),
    far enough that the box's bounding sphere fits the narrower field of view.
    """
    lo, hi = (np.asarray(b, dtype=float) for b in bounds)
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-9)
    w, h = resolution
    half = np.radians(view_angle) / 2.0  # VTK's view angle is vertical
    half = min(half, np.arctan(np.tan(half) * w / h))
    d = np.asarray(direction, dtype=float)
    d /= np.linalg.norm(d)
    pos = centre + d * radius / np.sin(half)
    return (tuple(map(float, pos)), tuple(map(float, centre)), tuple(map(float, view_up)))
