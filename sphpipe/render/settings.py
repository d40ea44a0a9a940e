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
from .camera import PRESETS, CameraSpec


class RenderError(ValueError):
    """Bad render input or settings (str: one line for the user)."""


@dataclasses.dataclass(frozen=True)
class RenderSettings:
    """Everything that decides the pixels of a frame (all lengths in m, temperatures in K).

    resolution : (width, height) pixels, even.
    color_by : 'temperature', 'material', 'phase' or 'object'.
    colormap : matplotlib colormap name (temperature).
    temperature_range : (low, high) fixed colour range.
    camera : CameraSpec (camera.py), resolved against the sequence's extent.
    shadows : bool, the surfaces' shadows on the floor.
    clip : bool, the cut-away view (the half nearest the camera cut off).
    see_through : bool, a liquid with a solid under its surface drawn translucent
        (canvas.SEE_THROUGH) unless its material sets an opacity.
    submerged : whether the sequence has a solid under a liquid's surface (decided over
        its frames by images.plan_meshes, so that the pool of a movie does not turn
        opaque and back from frame to frame), or None: each frame decides for itself.
    movie_fps : frames per second of the MP4.
    container : ((min), (max), open_top) of the tank drawn lightly, or None.
    particle_spacing : m, or None (the particle size in --particles images and on a cut).
    materials : ((r, g, b) or None, opacity or None) per material index (None: by
        phase; opacity None: the scene sets none).
    object_material : material index of each object id (the scene's objects, then its
        emitters), empty when not known.
    """

    resolution: tuple = (1280, 720)
    color_by: str = "temperature"
    colormap: str = "coolwarm"
    temperature_range: tuple = (283.15, 303.15)
    camera: CameraSpec = CameraSpec()
    shadows: bool = True
    clip: bool = False
    see_through: bool = True
    submerged: bool | None = None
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
        # an opacity the scene leaves out is None: the canvas decides (see_through)
        mats.append((rgb, float(m.opacity) if m is not None and "opacity" in m.model_fields_set
                     else None))
    owners = list(scene.objects) + list(scene.emitters)
    objects = tuple(names.index(o.material) if o.material in names else -1 for o in owners)
    return tuple(mats), objects


def settings_for(frames_path=None, color_by=None, resolution=None, shadows=None,
                 colormap=None, temperature_range=None, clip=None, camera=None,
                 azimuth=None, elevation=None, distance=None, camera_position=None,
                 focal_point=None, fps=None, see_through=None, data_temperature=None):
    """RenderSettings from the scene in ``frames_path`` (may be None) and CLI overrides.

    ``data_temperature``: (lowest, highest) temperature of the data to draw, used where
    there is no scene (meshes of another tool's particles, a frame file moved away): the
    colour range is the data's own, and ``auto`` colours by temperature when they differ.

    ``camera``: None or 'scene' (the scene's [render] camera), or a preset name (camera.
    PRESETS), which replaces the scene's camera; ``azimuth``, ``elevation``, ``distance``,
    ``camera_position``, ``focal_point`` then override its parts one by one. ``fps``:
    the movie's frames per second (default: the scene's render.movie_fps, else its fps).
    """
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
    else:
        if r.movie_fps:
            extra["movie_fps"] = float(r.movie_fps)
        if data_temperature is not None:
            lo, hi = (float(v) for v in data_temperature)
            mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo), 0.5)
            extra["temperature_range"] = (mid - half, mid + half)
            extra["varied_temperature"] = hi > lo
    if fps is not None:
        if not (np.isfinite(fps) and 0 < fps <= 240):
            raise RenderError(f"--fps {fps}: expected frames per second above 0, at most 240")
        extra["movie_fps"] = float(fps)
    by = color_by or r.color_by
    if by == "auto":
        by = "temperature" if extra.get("varied_temperature") else "material"
    extra.pop("varied_temperature", None)
    view = camera_spec(r, camera, azimuth, elevation, distance, camera_position, focal_point)
    s = RenderSettings(resolution=tuple(resolution or r.resolution),
                       color_by=by, colormap=colormap or r.colormap,
                       shadows=r.shadows if shadows is None else bool(shadows),
                       clip=r.clip if clip is None else bool(clip), camera=view,
                       see_through=r.see_through if see_through is None else bool(see_through),
                       **extra)
    if temperature_range is not None:
        s = dataclasses.replace(s, temperature_range=tuple(temperature_range))
    return validate(s)


def camera_spec(render, camera=None, azimuth=None, elevation=None, distance=None,
                camera_position=None, focal_point=None):
    """CameraSpec of the scene's ``render`` section with the command line's overrides
    (settings_for says which)."""
    if camera not in (None, "scene") and camera not in PRESETS:
        raise RenderError(f"--camera {camera}: expected one of {', '.join(PRESETS)} or scene")
    if camera not in (None, "scene") and camera_position is not None:
        raise RenderError(f"--camera {camera} and --camera-position: a preset is fitted "
                          f"along its own direction; give one of them")
    for name, v in (("azimuth", azimuth), ("elevation", elevation)):
        if v is not None and not (np.isfinite(v) and abs(v) <= 360):
            raise RenderError(f"--{name} {v}: expected degrees from -360 to 360")
    if distance is not None and not (np.isfinite(distance) and 0 < distance <= 1e6):
        raise RenderError(f"--distance {distance}: expected metres above 0")
    for name, v in (("camera-position", camera_position), ("focal-point", focal_point)):
        if v is not None and not (len(v) == 3 and np.all(np.isfinite(v))
                                  and np.all(np.abs(v) <= 1e6)):
            raise RenderError(f"--{name} {v}: expected three finite coordinates (m)")
    if camera in (None, "scene"):  # the scene's camera, its parts overridden
        spec = CameraSpec(preset=render.camera,
                          position=_vec(render.camera_position), focal_point=_vec(
                              render.focal_point), view_up=tuple(render.view_up),
                          azimuth=float(render.azimuth), elevation=float(render.elevation),
                          distance=render.distance)
    else:
        spec = CameraSpec(preset=camera, view_up=tuple(render.view_up))
    changes = {k: v for k, v in (("position", _vec(camera_position)),
                                 ("focal_point", _vec(focal_point)),
                                 ("azimuth", azimuth), ("elevation", elevation),
                                 ("distance", distance)) if v is not None}
    spec = dataclasses.replace(spec, **changes)
    if not np.linalg.norm(spec.view_up) > 0:
        raise RenderError("render.view_up: expected a direction, not zero")
    return spec


def _vec(v):
    return None if v is None else tuple(float(c) for c in v)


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
