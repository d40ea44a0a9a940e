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
    color_by : 'temperature', 'material', 'phase' or 'object'.
    colormap : matplotlib colormap name (temperature).
    temperature_range : (low, high) fixed colour range.
    camera : ((position), (focal point), (view up)), or None to fit to the sequence.
    shadows : bool, the surfaces' shadows on the floor.
    clip : bool, the cut-away view (the half nearest the camera cut off).
    movie_fps : frames per second of the MP4.
    container : ((min), (max), open_top) of the tank drawn lightly, or None.
    particle_spacing : m, or None (the particle size in --particles images and on a cut).
    materials : ((r, g, b) or None, opacity) per material index (None: by phase).
    object_material : material index of each object id (the scene's objects, then its
        emitters), empty when not known.
    """

    resolution: tuple = (1280, 720)
    color_by: str = "temperature"
    colormap: str = "coolwarm"
    temperature_range: tuple = (283.15, 303.15)
    camera: tuple | None = None
    shadows: bool = True
    clip: bool = False
    movie_fps: float = 30.0
    container: tuple | None = None
    particle_spacing: float | None = None
    materials: tuple = ()
    object_material: tuple = ()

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


def _materials(scene, names):
    """(materials, object_material) of RenderSettings for a scene whose material indices
    follow ``names`` (the frame file's material_names)."""
    import matplotlib.colors

    names = [str(n) for n in names] or list(scene.materials)
    mats = []
    for n in names:
        m = scene.materials.get(n)
        rgb = (tuple(float(c) for c in matplotlib.colors.to_rgb(m.color))
               if m is not None and m.color is not None else None)
        mats.append((rgb, float(m.opacity) if m is not None else 1.0))
    owners = list(scene.objects) + list(scene.emitters)
    objects = tuple(names.index(o.material) if o.material in names else -1 for o in owners)
    return tuple(mats), objects


def settings_for(frames_path=None, color_by=None, resolution=None, shadows=None,
                 colormap=None, temperature_range=None, clip=None):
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
        extra["materials"], extra["object_material"] = _materials(
            scene, attrs.get("material_names", ()))
    elif r.movie_fps:
        extra["movie_fps"] = float(r.movie_fps)
    camera = None
    if r.camera_position is not None:
        focal = r.focal_point if r.focal_point is not None else (0.0, 0.0, 0.0)
        camera = (tuple(r.camera_position), tuple(focal), tuple(r.view_up))
    by = color_by or r.color_by
    if by == "auto":
        by = "temperature" if extra.get("varied_temperature") else "material"
    extra.pop("varied_temperature", None)
    s = RenderSettings(resolution=tuple(resolution or r.resolution),
                       color_by=by, colormap=colormap or r.colormap,
                       shadows=r.shadows if shadows is None else bool(shadows),
                       clip=r.clip if clip is None else bool(clip), camera=camera, **extra)
    if temperature_range is not None:
        s = dataclasses.replace(s, temperature_range=tuple(temperature_range))
    return validate(s)


def validate(s):
    w, h = s.resolution
    if not (16 <= w <= 8192 and 16 <= h <= 8192 and w % 2 == 0 and h % 2 == 0):
        raise RenderError(f"--resolution {w}x{h}: expected even sizes from 16 to 8192")
    if s.color_by not in ("temperature", "material", "phase", "object"):
        raise RenderError(f"--color-by {s.color_by}: expected temperature, material, phase "
                          f"or object")
    lo, hi = s.temperature_range
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise RenderError(f"temperature range {lo}..{hi}: expected low < high")
    import matplotlib

    if s.colormap not in matplotlib.colormaps:
        raise RenderError(f"colormap {s.colormap!r}: not a matplotlib colormap name "
                          f"(e.g. coolwarm, inferno, viridis)")
    return s


VIEW_ANGLE = 30.0  # degrees, vertical: the canvas's camera and every fit to it


def fit_camera(bounds, resolution, view_up=(0.0, 0.0, 1.0), direction=(0.35, -1.0, 0.55),
               view_angle=VIEW_ANGLE, margin=0.08):
    """Camera (position, focal point, view up) that shows the box ``bounds`` (lo, hi) whole.

    Looks at the box centre from ``direction`` (front, a little from the right and above),
    as close as lets every corner of the box lie inside the picture with ``margin`` (a
    share of the half-width and half-height) to spare. ``view_angle`` is VTK's, vertical.
    """
    lo, hi = (np.asarray(b, dtype=float) for b in bounds)
    centre = 0.5 * (lo + hi)
    d = np.asarray(direction, dtype=float)
    d /= np.linalg.norm(d)
    up = np.asarray(view_up, dtype=float)
    up = up - np.dot(up, d) * d
    up /= np.linalg.norm(up)
    right = np.cross(up, d)
    w, h = resolution
    tan_v = np.tan(np.radians(view_angle) / 2.0) * (1.0 - margin)
    tan_h = np.tan(np.radians(view_angle) / 2.0) * w / h * (1.0 - margin)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])]) - centre
    ahead = corners @ d
    dist = np.max(np.maximum(ahead + np.abs(corners @ right) / tan_h,
                             ahead + np.abs(corners @ up) / tan_v))
    dist = max(float(dist), 1e-9, 1.01 * float(np.max(ahead)))
    pos = centre + d * dist
    return (tuple(map(float, pos)), tuple(map(float, centre)), tuple(map(float, up)))
