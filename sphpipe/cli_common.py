"""What the commands share: one-line errors, the progress display, and the options that
several commands take (declared once: a stage's own command and `run`, `sweep` and
`batch`, which pass them on)."""

import sys

import click

from .io.meshes import DEFAULT_FORMAT


def fail(msg, code=2):
    """Print ``error: msg`` on stderr (one line) and exit with ``code``."""
    click.echo(f"error: {msg}", err=True)
    sys.exit(code)


class Progress:
    """Progress of a long stage: a tqdm bar on a terminal; without one (a batch job, a
    log file) a plain line on stderr at the start, then every PROGRESS_INTERVAL seconds
    (environment variable SPHPIPE_PROGRESS_INTERVAL, default 5) and at the end: done of
    total, the stage's own figures, elapsed and estimated time left. ``show``: True (bar
    even without a terminal), False (nothing), None (bar on a terminal, else lines)."""

    def __init__(self, desc, show=None, unit="frame"):
        self.desc, self.unit = desc, unit
        tty = sys.stderr.isatty()
        self.mode = None if show is False else ("bar" if show or tty else "lines")
        self.bar = None
        self.t0 = self.last = None
        self.done0 = 0

    def __call__(self, done, total, info=""):
        if self.mode == "bar":
            if self.bar is None:
                from tqdm import tqdm
                self.bar = tqdm(total=total, unit=self.unit, desc=self.desc, file=sys.stderr)
            if info:
                self.bar.set_postfix_str(info)
            self.bar.update(done - self.bar.n)
        elif self.mode == "lines":
            import os
            import time
            now = time.monotonic()
            every = float(os.environ.get("SPHPIPE_PROGRESS_INTERVAL", "5"))
            if self.t0 is None:
                self.t0, self.done0 = now, done
            if self.last is not None and now - self.last < every and done < total:
                return
            self.last = now
            el = now - self.t0
            left = ""
            if done > self.done0 and done < total:
                left = f", {_clock(el / (done - self.done0) * (total - done))} left"
            click.echo(f"{self.desc}: {self.unit} {done}/{total} {info} "
                       f"({_clock(el)} elapsed{left})".replace("  ", " "), err=True)

    def note(self, line):
        """A line of its own among the progress (above the bar; none with --no-progress)."""
        if self.mode == "bar" and self.bar is not None:
            self.bar.write(f"{self.desc.rstrip()}: {line}", file=sys.stderr)
        elif self.mode is not None:
            click.echo(f"{self.desc.rstrip()}: {line}", err=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _clock(seconds):
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


# --progress/--no-progress, the display of every long command (Progress)
progress_option = click.option(
    "--progress/--no-progress", default=None,
    help="Progress bar (default: a bar when stderr is a terminal, else a plain line every "
         "few seconds); --no-progress prints none.")


def options(*decorators):
    """Several click options as one decorator: a stage's options declared once, for its
    own command and for run, which passes them on."""
    def apply(f):
        for d in reversed(decorators):
            f = d(f)
        return f
    return apply


surface_options = options(
    click.option("--format", "fmt", default=DEFAULT_FORMAT, show_default=True,
                 help="Mesh format(s), comma-separated: vtu (ParaView, PyVista; the "
                      "default), ply (Blender), vtk, obj, stl, usd (one time-sampled "
                      "surface.usdc for Blender, Houdini, usdview, built from the VTUs, "
                      "which are written too unless ply or vtk is asked for; needs "
                      "usd-core: pip install 'sphpipe[usd]'); vtu, ply, vtk and usd keep "
                      "temperature, phase, object_id, velocity and the normals; "
                      "coordinates are float32."),
    click.option("--no-correction", is_flag=True,
                 help="Plain Zhu & Bridson 2005 (f = 1) instead of the paper's correction."),
    click.option("--influence-radius", type=float, default=None,
                 help="i_r of Eq. 24 in metres (default 2 particle spacings; alone, it is "
                      "the liquids' i_r too)."),
    click.option("--radius", type=float, default=None,
                 help="R of Eq. 23 in metres (default 0.6 particle spacings; alone, it is "
                      "the liquids' R too)."),
    click.option("--liquid-influence-radius", type=float, default=None,
                 help="i_r for liquid particles in metres (default 3 particle spacings: "
                      "no ridges along the rows of a flowing liquid's particles)."),
    click.option("--liquid-radius", type=float, default=None,
                 help="R for liquid particles in metres (default 0.82 particle spacings)."),
    click.option("--iso", type=float, default=None,
                 help="Level of the implicit function phi the surface is drawn at, in "
                      "metres (default 0, the paper's surface): more moves the surface "
                      "outward, less inward; between -R and i_r - R."),
    click.option("--grid-spacing", type=float, default=None,
                 help="Marching-cubes node spacing in metres (default half a particle "
                      "spacing)."),
    click.option("--by", "by", default=None, type=click.Choice(["phase"]),
                 help="Separate surfaces: 'phase' writes frame_N_liquid and frame_N_solid "
                      "meshes."),
    click.option("--materials", "materials", default=None, metavar="NAME[,NAME...]",
                 help="Only the particles of these materials (the scene's names, "
                      "comma-separated): a shell formed in a pool, lifted out of it."),
    click.option("--smooth", "smooth_iterations", default=0, show_default=True,
                 type=click.IntRange(min=0),
                 help="Taubin smoothing iterations after marching cubes (trimesh); 0 = off."),
    click.option("--decimate", default=0.0, show_default=True,
                 type=click.FloatRange(0.0, 0.99),
                 help="Fraction of triangles to remove by quadric decimation "
                      "(fast-simplification); 0 = off."),
)

workers_option = click.option(
    "--workers", default=1, show_default=True, type=click.IntRange(min=1),
    help="Frames reconstructed at once, one process each (Numba threads are shared out "
         "among them).")

render_options = options(
    click.option("--color-by", type=click.Choice(["auto", "temperature", "material", "phase",
                                                  "object"]),
                 default=None,
                 help="Colour by temperature (fixed range from the scene; without one, "
                      "the meshes' own), material (each material's colour), phase or "
                      "object; auto: temperature when the objects start at different "
                      "temperatures (without a scene: when the meshes' differ), else "
                      "material [default: the scene's render.color_by]."),
    click.option("--resolution", default=None, metavar="WxH",
                 help="Image size in pixels [default: the scene's, 1280x720]."),
    click.option("--colormap", default=None, help="Matplotlib colormap for temperature."),
    click.option("--shadows/--no-shadows", default=None,
                 help="Shadows on the floor [default: the scene's render.shadows, on]."),
    click.option("--clip/--no-clip", default=None,
                 help="Cut-away view: the half nearest the camera cut off, the particles on "
                      "the cut drawn [default: the scene's render.clip, off]."),
    click.option("--see-through/--opaque", "see_through", default=None,
                 help="A liquid with a solid under its surface drawn translucent unless its "
                      "material sets an opacity; --opaque: never [default: the scene's "
                      "render.see_through, on]."),
    click.option("--camera", type=click.Choice(["scene", "oblique", "front", "side", "top"]),
                 default=None,
                 help="Camera preset, fitted to the action: oblique (front, a little from "
                      "the right and above), front, side (from +x) or top; scene: the "
                      "scene's [render] camera [default: scene]."),
    click.option("--azimuth", type=float, default=None, metavar="DEG",
                 help="Turn the camera about the vertical through the focal point from the "
                      "preset's (or --camera-position's) view, counter-clockwise seen from "
                      "above [default: the scene's render.azimuth, 0]."),
    click.option("--elevation", type=float, default=None, metavar="DEG",
                 help="Tilt the camera up from that view (its elevation stays within -90 "
                      "to 90) [default: the scene's render.elevation, 0]."),
    click.option("--distance", type=float, default=None, metavar="M",
                 help="Camera distance from the focal point in metres [default: fitted]."),
    click.option("--camera-position", default=None, metavar="X,Y,Z",
                 help="Camera position in metres, instead of a preset's fitted one."),
    click.option("--focal-point", default=None, metavar="X,Y,Z",
                 help="Point the camera looks at, in metres [default: the action's centre]."),
    click.option("--fps", type=float, default=None,
                 help="Frames per second of the movie [default: the scene's "
                      "render.movie_fps, else its simulation.fps]."),
)

RENDER_KEYS = ("color_by", "resolution", "colormap", "shadows", "clip", "see_through",
               "camera", "azimuth", "elevation", "distance", "camera_position",
               "focal_point", "fps")


def render_kwargs(o):
    """render_meshes' keywords from the render options ``o`` (a mapping with
    RENDER_KEYS); a malformed size or point fails with one line."""
    kwargs = {k: o[k] for k in RENDER_KEYS}
    kwargs["resolution"] = parse_resolution(o["resolution"])
    for key in ("camera_position", "focal_point"):
        kwargs[key] = parse_point(o[key], "--" + key.replace("_", "-"))
    return kwargs


def frames_option(what):
    """``--frames START:STOP:STEP`` (read by io.frames.parse_frames), ``what``: what the
    command does with them."""
    return click.option("--frames", "frame_spec", default=None, metavar="START:STOP:STEP",
                        help=f"Frames to {what} (a Python slice of frame numbers, or one "
                             f"number; default all).")


def parse_point(text, option):
    """(x, y, z) of an ``X,Y,Z`` option value (None when not given); a malformed value
    fails with one line."""
    if text is None:
        return None
    try:
        p = tuple(float(v) for v in text.split(","))
    except ValueError:
        p = ()
    if len(p) != 3:
        fail(f"{option} {text}: expected X,Y,Z in metres, e.g. 0.3,-1.2,0.4")
    return p


SURFACE_KEYS = ("fmt", "no_correction", "materials", "influence_radius", "radius", "liquid_influence_radius",
                "liquid_radius", "grid_spacing", "by", "smooth_iterations", "decimate", "iso")


def surface_kwargs(o, workers=None):
    """reconstruct_file's keywords from the surface options ``o`` (a mapping with
    SURFACE_KEYS; lengths checked)."""
    for key in ("influence_radius", "radius", "liquid_influence_radius", "liquid_radius",
                "grid_spacing"):
        val = o[key]
        if val is not None and not val > 0:
            fail(f"--{key.replace('_', '-')}: expected a length greater than 0, got {val}")
    kwargs = {k: o[k] for k in SURFACE_KEYS if k != "no_correction"}
    kwargs["correction"] = not o["no_correction"]
    return kwargs if workers is None else dict(kwargs, workers=workers)


def damaged(bad):
    """One stderr line per damaged frame that was skipped, then exit 1."""
    for line in bad:
        click.echo(f"error: {line}; skipped", err=True)
    if bad:
        sys.exit(1)


def parse_resolution(text):
    """(width, height) of ``--resolution WxH`` (None when not given); a malformed value
    fails with one line."""
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        fail(f"--resolution {text}: expected WIDTHxHEIGHT, e.g. 1280x720")
    return (w, h)
