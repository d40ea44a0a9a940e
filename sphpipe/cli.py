"""Command line: a thin click layer over library functions that tests call directly."""

import sys

import click

from . import __version__
from .cli_batch import register as _register_batch
from .cli_export import register as _register_export
from .cli_info import register as _register_info
from .cli_common import (Progress, damaged, fail, frames_option, progress_option,
                         render_kwargs, render_options, surface_kwargs, surface_options,
                         workers_option)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="sphpipe")
def main():
    """sphpipe: unified SPH fluids and solids (Solenthaler et al. 2007)."""


@main.command()
@click.argument("scene", required=False, type=click.Path(dir_okay=False))
@click.option("-o", "--output", "output", default=None, type=click.Path(dir_okay=False),
              help="Frame file to write (HDF5).")
@click.option("--scale", type=float, default=1.0, show_default=True,
              help="Resolution factor: the particle spacing is divided by it (0.5 = an eighth of the particles).")
@click.option("--set", "overrides", multiple=True, metavar="KEY.PATH=VALUE",
              help="Override a scene value, e.g. --set simulation.duration=0.5 (repeatable).")
@click.option("--resume", "resume", default=None, type=click.Path(dir_okay=False),
              metavar="OUT.h5",
              help="Go on from the checkpoint of a stopped or killed run (OUT.h5.ckpt); "
                   "SCENE may be left out (if given, it must be the run's scene).")
@progress_option
def simulate(scene, output, scale, overrides, resume, progress):
    """Simulate SCENE (a TOML file) and write frames to OUTPUT.

    SIGINT (Ctrl-C) or SIGTERM finish the step in progress, write a checkpoint and exit
    (130 or 143); `sphpipe simulate --resume OUTPUT` then goes on from there.

    \b
    Example:
      sphpipe simulate scenes/dam_break.toml -o out/dam_break.h5 --scale 0.5"""
    import os

    from .threads import ThreadGovernor

    # first, so that its first look at the machine covers the start-up (threads.py); it
    # polls during the run only, when the bar below exists
    governor = ThreadGovernor(note=lambda line: bar.note(line))
    from .io.frames import FormatError
    from .scene import SceneError, load_scene
    from .sim.checkpoint import CheckpointError
    from .sim.signals import StopOnSignals
    from .sim.run import simulate as run_sim

    if resume is not None:
        if output is not None and os.path.abspath(output) != os.path.abspath(resume):
            fail(f"--resume {resume} and -o {output}: a resumed run writes on into the file it "
                 "resumes; give one of them")
        output = resume
    elif scene is None or output is None:
        fail("simulate needs SCENE and -o OUTPUT (or --resume OUTPUT to go on with a "
             "stopped run)")
    loaded = None
    if scene is not None:
        try:
            loaded = load_scene(scene, scale=scale, overrides=overrides)
        except SceneError as e:
            fail(str(e))
    name = loaded.scene.name if loaded is not None else os.path.basename(output)
    bar = Progress(name, progress)

    def report(done, total, t, rate, info=""):
        if governor.threads < governor.limit:
            info = f"{info} {governor.threads} of {governor.limit} threads".strip()
        bar(done, total, f"t={t:.3f}s {rate:,.0f} steps/s {info}".rstrip())

    try:
        with StopOnSignals() as stop, governor:
            result = run_sim(loaded, output, progress=report, stop=governor.wrap_stop(stop),
                             resume=resume is not None)
    except (SceneError, FormatError, CheckpointError) as e:
        bar.close()
        fail(str(e))
    except KeyboardInterrupt:
        bar.close()
        fail(f"interrupted; the finished frames are kept in {output} (complete = false)", 130)
    bar.close()
    if result.error:
        fail(result.error, 3)
    if result.interrupted:
        fail(_stopped_line(result, output), 128 + int(result.interrupted))
    done = (f"frames {result.resumed_from}..{result.frames - 1} (resumed)"
            if result.resumed_from is not None else f"{result.frames} frames")
    click.echo(f"wrote {done} of {result.particles} particles "
               f"({result.steps} steps, {result.time:.3f} s simulated, "
               f"{result.wall_seconds:.1f} s wall) to {output}")
    if result.escaped:
        click.echo(f"note: {result.escaped} particles splashed over the walls of the open "
                   f"container and were fixed on the ground outside it (phase 3)")


def _stopped_line(result, output):
    import signal

    name = signal.Signals(result.interrupted).name
    return (f"stopped by {name} at t = {result.time:.4g} s (step {result.steps}, "
            f"{result.frames} of {result.total_frames} frames written); resume with: "
            f"sphpipe simulate --resume {output}")


@main.command()
@click.argument("frames", type=click.Path())
@click.option("-o", "--output", "output", required=True, type=click.Path(file_okay=False),
              help="Folder for the meshes (created if missing).")
@click.option("--frames", "frame_spec", default=None, metavar="START:STOP:STEP",
              help="Frames to reconstruct (Python slice of frame numbers; default all).")
@click.option("--force", is_flag=True, help="Rewrite meshes that exist with the same settings.")
@click.option("--spacing", type=float, default=None, metavar="M",
              help="Particle spacing in metres of other tools' particle files (twice "
                   "splashsurf's -r); required for them.")
@click.option("--up", "up", default=None, type=click.Choice(["z", "y"]),
              help="The up axis of other tools' particle files: y for SPlisHSPlasH's and "
                   "Houdini's, turned to sphpipe's z [default: z].")
@surface_options
@workers_option
@progress_option
def reconstruct(frames, output, frame_spec, force, spacing, up, workers, progress, **surface):
    """Reconstruct one surface mesh per frame of FRAMES into OUTPUT.

    FRAMES is a frame file (HDF5), or other tools' particle files: a VTK, VTU, PLY, XYZ
    or BGEO file, a quoted glob pattern or a folder of them (file k, in the order of the
    numbers in their names, is frame k).

    \b
    Example:
      sphpipe reconstruct out/dam_break.h5 -o out/meshes --smooth 5
      sphpipe reconstruct 'out/particles_*.vtk' -o out/meshes --spacing 0.02
      sphpipe reconstruct 'splish/vtk/ParticleData_Fluid_*.vtk' -o m --spacing 0.05 --up y"""
    from .io.frames import FormatError
    from .surface.run import parse_formats, reconstruct_file

    kwargs = surface_kwargs(surface, workers)
    by = kwargs["by"]
    bar = Progress("reconstruct", progress)

    def report(done, total):
        bar(done, total)

    try:
        r = reconstruct_file(frames, output, frames=frame_spec, force=force, progress=report,
                             spacing=spacing, up=up, **kwargs)
    except FormatError as e:
        fail(str(e))
    finally:
        bar.close()
    formats = parse_formats(kwargs["fmt"])  # valid: reconstruct_file took them
    shown = "vtu" if "vtu" in formats else formats[0]  # ParaView's PLY reader drops attributes
    series = "surface.{fmt}.series" if by is None else "surface_liquid/_solid.{fmt}.series"
    click.echo(f"wrote {r['written']} meshes, skipped {r['skipped']} up to date, in {output} "
               f"(open {series.format(fmt=shown)} in ParaView)")
    damaged(r["bad"])


@main.command(short_help="Render meshes (or a frame file's particles) to PNGs and a movie.")
@click.argument("source", type=click.Path())
@click.option("-o", "--output", "output", required=True, type=click.Path(file_okay=False),
              help="Folder for the PNGs (and movie.mp4).")
@click.option("--particles", is_flag=True,
              help="SOURCE is a frame file: draw its particles as spheres instead of meshes.")
@render_options
@frames_option("draw")
@click.option("--movie", is_flag=True, help="Also write movie.mp4 (H.264) from the PNGs.")
@click.option("--force", is_flag=True, help="Redraw images that are up to date.")
@progress_option
def render(source, output, particles, frame_spec, movie, force, progress, **looks):
    """Render the meshes in SOURCE (a folder from `sphpipe reconstruct`) to OUTPUT.

    \b
    Example:
      sphpipe render out/meshes -o out/png --movie
      sphpipe render out/meshes -o out/side --camera side --elevation 20 --frames 20"""
    from .render.images import render_meshes, render_particles
    from .render.offscreen import RenderUnavailable
    from .render.settings import RenderError

    options = render_kwargs(looks)
    bar = Progress("render", progress)
    try:
        fn = render_particles if particles else render_meshes
        r = fn(source, output, movie=movie, force=force, progress=bar, frames=frame_spec,
               **options)
    except (RenderError, RenderUnavailable) as e:
        fail(str(e))
    finally:
        bar.close()
    tail = f"; movie: {r['movie']}" if r["movie"] else ""
    click.echo(f"rendered {r['written']} images, skipped {r['skipped']} up to date, in "
               f"{output}{tail}")
    damaged(r.get("bad", ()))


@main.command("run", short_help="Simulate, reconstruct and render; skips what is up to date.")
@click.argument("scene", type=click.Path(dir_okay=False))
@click.option("-o", "--output", "output", required=True, type=click.Path(file_okay=False),
              help="Folder for SCENE.h5, meshes/ and png/ (with png/movie.mp4).")
@click.option("--scale", type=float, default=1.0, show_default=True,
              help="Resolution factor: the particle spacing is divided by it.")
@click.option("--set", "overrides", multiple=True, metavar="KEY.PATH=VALUE",
              help="Override a scene value (repeatable).")
@surface_options
@workers_option
@render_options
@frames_option("reconstruct and render (the simulation always runs whole)")
@click.option("--force", is_flag=True, help="Redo every stage.")
@progress_option
def run_command(scene, output, scale, overrides, workers, frame_spec, force, progress,
                **opts):
    """Simulate, reconstruct and render SCENE into OUTPUT, skipping stages that are up to date.

    A simulation that was stopped or killed goes on from its checkpoint. SIGINT or
    SIGTERM during the simulation write a checkpoint and exit (130 or 143); run the same
    command again to go on.

    \b
    Example:
      sphpipe run scenes/dam_break.toml -o out/dam_break --format vtu
      sphpipe run scenes/dam_break.toml -o out/db --frames 10:30 --camera front --fps 10"""
    from .threads import ThreadGovernor

    # first, so that its first look at the machine covers the start-up (threads.py)
    governor = ThreadGovernor(note=lambda line: _note_run(bars, line))
    from .io.frames import FormatError
    from .pipeline import SimulationFailed, SimulationStopped, run_pipeline
    from .render.offscreen import RenderUnavailable
    from .render.settings import RenderError
    from .scene import SceneError
    from .sim.checkpoint import CheckpointError
    from .sim.signals import StopOnSignals

    surface = surface_kwargs(opts, workers)
    looks = render_kwargs(opts)
    bars = {}

    def report(stage, done, total):
        if stage != "simulate":
            governor.restore()  # the surfaces and images on the process's own threads
        if stage not in bars:
            for b in bars.values():
                b.close()
            bars[stage] = Progress(f"{stage:11s}", progress)
        bars[stage](done, total)

    def close():
        for b in bars.values():
            b.close()

    try:
        with StopOnSignals() as stop, governor:
            report_lines, movie = run_pipeline(scene, output, scale=scale, overrides=overrides,
                                               force=force, progress=report,
                                               stop=governor.wrap_stop(stop),
                                               surface=surface, looks=looks,
                                               frames=frame_spec)
    except (SceneError, FormatError, RenderError, RenderUnavailable, CheckpointError) as e:
        close()
        fail(str(e))
    except SimulationFailed as e:
        close()
        fail(str(e), 3)
    except SimulationStopped as e:
        close()
        import signal

        fail(f"stopped by {signal.Signals(e.signum).name} during the simulation ({e}); run "
             "the same command again to go on from there", 128 + e.signum)
    close()
    for name, msg, _ in report_lines:
        click.echo(f"{name:11s} {msg}")
    if not any(did for _, _, did in report_lines):
        click.echo("nothing to do: every stage is up to date")
    click.echo(f"movie: {movie}")
    damaged(report_lines.bad)


def _note_run(bars, line):
    """A line of the thread governor during `run`: above the simulate stage's bar."""
    bar = bars.get("simulate")
    if bar is not None:
        bar.note(line)
    else:
        click.echo(f"simulate: {line}", err=True)


_register_batch(main)  # sweep and batch (cli_batch.py)
_register_info(main)  # info (cli_info.py)
_register_export(main)  # export (cli_export.py)


def run():
    """Console entry point: click's own usage errors become one line and exit code 2; a
    system error no command caught (a folder that cannot be made, a full disk) one line
    and exit code 1."""
    if len(sys.argv) == 1:  # no command: the usage on its own lines, as a usage error
        with click.Context(main, info_name="sphpipe") as ctx:
            click.echo(main.get_help(ctx), err=True)
        sys.exit(2)
    try:
        code = main(standalone_mode=False)
    except click.exceptions.Abort:
        fail("aborted", 130)
    except OSError as e:
        from .io.frames import os_error_text

        where = f"{e.filename}: " if getattr(e, "filename", None) else ""
        fail(f"{where}{os_error_text(e)}", 1)
    except click.ClickException as e:
        msg = e.format_message().replace("\n", " ")
        fail(msg, e.exit_code if isinstance(e, click.UsageError) else 1)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    run()
