"""`sphpipe info`: what a run did, from its frame file (sphpipe.io.frames.info); the text
layout is here (summary_lines), the figures are the library's.

register(main) adds it to the command group (cli.py calls it).
"""

import json

import click

from .cli_common import fail

LABEL = 12  # width of the "name:" column


def _row(label, text):
    return f"{label + ':' if label else '':<{LABEL}}{text}"


def _point(v):
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def _box(b):
    return f"{_point(b['min'])} to {_point(b['max'])} m" if b else "no particles in the scene"


def _seconds(s):
    text = f"{s:.2f} s"
    if s >= 60:
        m, sec = divmod(int(round(s)), 60)
        text += f" ({m // 60}:{m % 60:02d}:{sec:02d})"
    return text


def _counts(counts):
    """'990 liquid, 10 boundary' (the phases with particles), '0' without any."""
    return ", ".join(f"{n} {p}" for p, n in counts.items() if n) or "0"


def _solver_lines(s):
    steps = "steps not recorded" if s["steps"] is None else f"{s['steps']} steps"
    head = f"{s['name'] or 'not recorded'}, {steps}"
    if s["dt_mean"] is not None:
        head += f", mean dt {s['dt_mean']:.2e} s"
    lines = [_row("solver", head)]
    if s["step_bound"]:
        shares = ", ".join(f"{b} {100 * v:.0f}%" for b, v in s["step_bound"].items())
        lines.append(_row("", f"step bound by {shares} (of the frames)"))
    if s["name"] == "dfsph":
        its = [f"{k} {s[k + '_iterations']:.1f}" for k in ("density", "divergence", "viscosity",
                                                           "elastic")
               if s[k + "_iterations"] is not None and (k != "elastic" or s[k + "_iterations"])]
        if its and s["density_iterations_max"] is not None:
            its[0] += f" (max {s['density_iterations_max']})"
        if its:
            lines.append(_row("", "iterations per step: " + ", ".join(its)))
        if s["density_error_mean"] is not None:
            err = f"density error: mean {100 * s['density_error_mean']:.3g}%"
            if s["density_error_max"] is not None:
                err += f", max {100 * s['density_error_max']:.3g}%"
            lines.append(_row("", err))
    return lines


def _material_lines(d):
    first, last = d["first"], d["last"]
    if first is None:
        return [_row("materials", ", ".join(d["materials"]))]
    name_w = max(LABEL, 2 + max(len(m) for m in d["materials"]) + 2)
    heads = [f"{which} frame ({fr['time'] or 0.0:.4f} s)"
             for which, fr in (("first", first), ("last", last))]
    cells = [(_counts(first["counts"][m]), _counts(last["counts"][m])) for m in d["materials"]]
    col_w = max(len(heads[0]), *(len(c[0]) for c in cells)) + 3
    lines = [f"{'materials:':<{name_w}}{heads[0]:<{col_w}}{heads[1]}"]
    lines += [f"{'  ' + m:<{name_w}}{a:<{col_w}}{b}" for m, (a, b) in zip(d["materials"], cells)]
    return lines


def summary_lines(d):
    """The lines `sphpipe info` prints for the summary ``d`` (io/frames.info)."""
    lines = [_row("file", d["path"]), _row("scene", d["scene"])]
    if d["scene_file"]:
        lines.append(_row("scene file", d["scene_file"]))
    lines.append(_row("frames", d["frames"]))
    lines.append(_row("time", f"{d['time']:.4f} s simulated"))
    wall = "not recorded"
    if d["wall_seconds"] is not None:
        wall = _seconds(d["wall_seconds"]) + " computing"
        if d["wall_seconds_frames"] < d["frames"]:
            wall += f" (recorded in {d['wall_seconds_frames']} of the {d['frames']} frames)"
    lines.append(_row("wall time", wall))
    lines.append(_row("complete", "yes" if d["complete"] else "no (run stopped early)"))
    lines.append(_row("particles", f"{d['particles']} (+ {d['boundary_particles']} wall "
                                   "particles)"))
    lines.append(_row("spacing", f"{d['particle_spacing']:g} m"))
    lines += _material_lines(d)
    if d["first"] is not None:
        lines.append(_row("bounds", f"first frame {_box(d['first']['bounds'])}"))
        lines.append(_row("", f"last frame  {_box(d['last']['bounds'])}"))
    lines.append(_row("container", _box(d["container"]) if d["container"] else "not recorded"))
    lines += _solver_lines(d["solver"])
    return lines


@click.command(short_help="Summarise a frame file: materials, phases, bounds, solver, time.")
@click.argument("frames", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True,
              help="Print the summary as one JSON object (keys: docs/frames.md).")
def info(frames, as_json):
    """Print what a run did: scene, materials, particles per material and phase in the
    first and last frame, bounds, the solver's figures, simulated and wall time.

    \b
    Example:
      sphpipe info out/dam_break.h5
      sphpipe info out/dam_break.h5 --json"""
    from .io.frames import FormatError, info as frame_info

    try:
        d = frame_info(frames)
    except FormatError as e:
        fail(str(e))
    if as_json:
        click.echo(json.dumps(d))
        return
    for line in summary_lines(d):
        click.echo(line)


def register(group):
    """Add `info` to the click group ``group``."""
    group.add_command(info)
