"""`sphpipe export`: a frame file's particles, one file per frame, for splashsurf,
ParaView, Houdini or a spreadsheet (sphpipe.io.export.export_particles).

register(main) adds it to the command group (cli.py calls it).
"""

import os

import click

from .cli_common import Progress, damaged, fail, progress_option


@click.command(short_help="Write each frame's particles to VTK, VTU, PLY, CSV or USD.")
@click.argument("frames", type=click.Path())
@click.option("-o", "--output", "output", required=True, type=click.Path(),
              help="Folder for the files (made if missing).")
@click.option("--format", "fmt", default="vtk", show_default=True, metavar="vtk|vtu|ply|csv|usd",
              help="vtk (legacy 4.2, binary: splashsurf's particles_{}.vtk), vtu (ParaView), "
                   "ply (binary; velocity as vx, vy, vz) or csv (a header of column "
                   "names) or usd (one particles.usdc of UsdGeomPoints, a time sample per "
                   "frame: Blender, Houdini; needs usd-core). bgeo is not available: the "
                   "error says why.")
@click.option("--frames", "frame_spec", default=None, metavar="START:STOP:STEP",
              help="Frames to export, a Python slice of frame numbers ('10:50:2') or one "
                   "frame number [default: all].")
@click.option("--boundary", is_flag=True,
              help="Also write the wall particles once, as boundary.EXT.")
@progress_option
def export(frames, output, fmt, frame_spec, boundary, progress):
    """Write the particles of FRAMES (a frame file) into OUTPUT, one file per frame
    (particles_000000.vtk, ...): positions as the points, every per-particle dataset
    and constant as point attributes; particles waiting in an emitter are left out.

    \b
    Example:
      sphpipe export out/dam_break.h5 -o out/particles --frames 0:61:10 --boundary"""
    from .io.export import ExportError, export_particles
    from .io.frames import FormatError

    bar = Progress("export", progress, unit="file")
    try:
        r = export_particles(frames, output, fmt, frames=frame_spec, boundary=boundary,
                             progress=bar)
    except (ExportError, FormatError) as e:
        fail(str(e))
    finally:
        bar.close()
    ext = fmt.strip().lower()
    walls = f" and {os.path.basename(r['boundary'])}" if r["boundary"] else ""
    files = "particles.usdc" if ext == "usd" else f"particles_NNNNNN.{ext}"
    click.echo(f"wrote {len(r['frames'])} frames as {files}{walls} in {output}")
    damaged(r["bad"])


def register(group):
    """Add `export` to the click group ``group``."""
    group.add_command(export)
