"""`sphpipe info`: a frame file's summary (sphpipe.io.frames.info).

register(main) adds it to the command group (cli.py calls it).
"""

import click

from .cli_common import fail


@click.command()
@click.argument("frames", type=click.Path(dir_okay=False))
def info(frames):
    """Print a summary of a frame file.

    \b
    Example:
      sphpipe info out/dam_break.h5"""
    from .io.frames import FormatError, info as frame_info

    try:
        d = frame_info(frames)
    except FormatError as e:
        fail(str(e))
    click.echo(f"file:       {d['path']}")
    click.echo(f"scene:      {d['scene']}")
    click.echo(f"frames:     {d['frames']}")
    click.echo(f"particles:  {d['particles']} (+ {d['boundary_particles']} wall particles)")
    click.echo(f"time:       {d['time']:.4f} s simulated")
    click.echo(f"spacing:    {d['particle_spacing']:g} m")
    click.echo(f"complete:   {'yes' if d['complete'] else 'no (run stopped early)'}")


def register(group):
    """Add `info` to the click group ``group``."""
    group.add_command(info)
