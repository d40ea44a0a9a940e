"""Generate the scene reference page ``docs/scene.md`` from the schema.

Run ``python -m sphpipe.scene.docs > docs/scene.md`` (or ``make docs``); the test
``tests/test_scene_docs.py`` checks that the committed page equals :func:`render`, so
the page cannot drift from :mod:`sphpipe.scene.schema`.

Every class in ``schema.SECTIONS`` gets a section with one table row per field: key,
type, default (or *required*), allowed range or values, and the description (which
carries the unit). Only the standard library and pydantic are used.
"""

import inspect
import json
import sys
import types
import typing
from pathlib import Path

from pydantic import BaseModel

from . import schema

EXAMPLE = Path(__file__).resolve().parents[2] / "scenes" / "dam_break.toml"
EXAMPLE_NAME = "scenes/dam_break.toml"
HEAT_EXAMPLE = Path(__file__).resolve().parents[2] / "scenes" / "wax_ball_hot_plate.toml"
HEAT_EXAMPLE_NAME = "scenes/wax_ball_hot_plate.toml"
JELLY_EXAMPLE = Path(__file__).resolve().parents[2] / "scenes" / "jelly_pool.toml"
JELLY_EXAMPLE_NAME = "scenes/jelly_pool.toml"
# what `sphpipe info` printed for one run of the jelly example at full scale, quoted on
# the page (its figures are that run's; tests/test_jelly_example.py asserts the melt it
# shows at --scale 0.5)
JELLY_INFO = """\
file:       out/jelly/jelly_pool.h5
scene:      jelly_pool
scene file: scenes/jelly_pool.toml
frames:     46
time:       1.5000 s simulated
wall time:  151.72 s (0:02:32) computing
complete:   yes
particles:  12900 (+ 15576 wall particles)
spacing:    0.008 m
materials:  first frame (0.0000 s)   last frame (1.5000 s)
  water     12000 liquid             12000 liquid
  jelly     900 elastic              900 liquid
bounds:     first frame (0.004, 0.004, 0.004) to (0.236, 0.156, 0.26) m
            last frame  (0.002303, 0.002584, 0.002594) to (0.2378, 0.1577, 0.1833) m
container:  (0, 0, 0) to (0.24, 0.16, 0.3) m
solver:     wcsph, 15215 steps, mean dt 9.86e-05 s
            step bound by sound 100% (of the frames)
"""


# ---------------------------------------------------------------------------
# where each class lives in a scene file


def _strip_annotated(ann):
    while typing.get_origin(ann) is typing.Annotated:
        ann = typing.get_args(ann)[0]
    return ann


def _models_in(ann):
    """The BaseModel classes an annotation names (through Annotated, Union, list, dict)."""
    ann = _strip_annotated(ann)
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return [ann]
    out = []
    for a in typing.get_args(ann):
        out += _models_in(a)
    return out


def _tag(cls):
    """(field, value) of a single-value Literal field: the discriminator of a union member."""
    for name, f in cls.model_fields.items():
        ann = _strip_annotated(f.annotation)
        if typing.get_origin(ann) is typing.Literal and len(typing.get_args(ann)) == 1:
            return name, typing.get_args(ann)[0]
    return None


def locations(root=schema.Scene):
    """Map each schema class to (anchor, title): where its keys are written in a file."""
    loc = {root: ("top-level", "Top level")}
    for key, f in root.model_fields.items():
        ann = _strip_annotated(f.annotation)
        origin = typing.get_origin(ann)
        for cls in _models_in(ann):
            if origin is dict:
                header = f"[{key}.NAME]"
            elif origin is list:
                header = f"[[{key}]]"
            else:
                header = f"[{key}]"
            tag = _tag(cls) if origin is list else None
            if tag:
                title = f"`{header}` with `{tag[0]} = {json.dumps(tag[1])}`"
                anchor = f"{key}-{tag[1]}"
            else:
                title = f"`{header}`"
                anchor = key
            loc[cls] = (anchor, title)
    return loc


def section_title(cls):
    """The heading text of the section documenting ``cls``."""
    return locations().get(cls, (cls.__name__.lower(), cls.__name__))[1]


# ---------------------------------------------------------------------------
# one table row per field


def _num(v):
    """Compact number for ranges: 10000, 0.5, 1e9, 1e-7."""
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e6:
        return str(int(v))
    s = f"{v:g}"
    return s.replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


def _toml(v):
    """A Python default written as a TOML value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _type_name(ann, loc):
    ann = _strip_annotated(ann)
    origin = typing.get_origin(ann)
    args = typing.get_args(ann)
    if ann is bool:
        return "boolean"
    if ann is float:
        return "number"
    if ann is int:
        return "integer"
    if ann is str:
        return "string"
    if origin is typing.Literal:
        return "string" if all(isinstance(a, str) for a in args) else "literal"
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"array of {_type_name(args[0], loc)}"
        return "[" + ", ".join(_type_name(a, loc) for a in args) + "]"
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        anchor, title = loc.get(ann, (ann.__name__.lower(), ann.__name__))
        return f"table, see [{title}](#{anchor})"
    if origin is dict:
        inner = ", ".join(f"[{loc[m][1]}](#{loc[m][0]})"
                          for m in _models_in(args[1]) if m in loc)
        return f"tables by name, see {inner}" if inner else "table"
    if origin is list:
        models = [m for m in _models_in(args[0]) if m in loc]
        if models:
            return "array of tables, one of " + ", ".join(
                f"[`{_tag(m)[1]}`](#{loc[m][0]})" if _tag(m) else f"[{m.__name__}](#{loc[m][0]})"
                for m in models)
        return f"array of {_type_name(args[0], loc)}"
    if origin in (typing.Union, types.UnionType):
        named = [_type_name(a, loc) for a in args if a is not type(None)]
        return " or ".join(named) + (", optional" if type(None) in args else "")
    return getattr(ann, "__name__", str(ann))


def _constraints(f):
    """Range and allowed-value text of a field (empty if unconstrained)."""
    out = []
    ann = _strip_annotated(f.annotation)
    if typing.get_origin(ann) is typing.Literal:
        vals = typing.get_args(ann)
        if len(vals) == 1:
            out.append(f"must be `{_toml(vals[0])}`")
        else:
            out.append("one of " + ", ".join(f"`{_toml(v)}`" for v in vals))
    container = typing.get_origin(ann) in (dict, list)
    for m in f.metadata:  # annotated_types constraints, read by attribute name
        for attr, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
            v = getattr(m, attr, None)
            if v is not None:
                out.append(f"{op} {_num(v)}")
        n = getattr(m, "min_length", None)
        if n is not None:
            if container:
                out.append(f"at least {n} entr{'y' if n == 1 else 'ies'}")
            else:
                out.append("not empty" if n == 1 else f"length >= {n}")
        n = getattr(m, "max_length", None)
        if n is not None:
            out.append(f"length <= {n}")
    return ", ".join(out)


def _cell(text):
    return str(text).replace("|", "\\|").replace("\n", " ")


def field_rows(cls, loc):
    """(key, type, default, allowed, description) for each field of ``cls``."""
    tag = _tag(cls)
    names = list(cls.model_fields)
    if tag:  # the discriminator first: it says which table this is
        names.remove(tag[0])
        names.insert(0, tag[0])
    rows = []
    for name in names:
        f = cls.model_fields[name]
        if f.is_required():
            default = "required"
        else:
            value = f.get_default(call_default_factory=True)
            # an optional key's default that depends on other keys is said on the key
            extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
            default = (extra.get("default_text", "not set") if value is None
                       else "see the table" if isinstance(value, BaseModel)
                       else f"`{_toml(value)}`")
        desc = f.description
        if not desc:  # a nested table: its class docstring says what it is
            models = _models_in(f.annotation)
            desc = inspect.cleandoc(models[0].__doc__ or "") if len(models) == 1 else ""
        rows.append((f"`{name}`", _type_name(f.annotation, loc), default, _constraints(f), desc))
    return rows


def _section(cls, loc):
    anchor, title = loc.get(cls, (cls.__name__.lower(), cls.__name__))
    doc = inspect.cleandoc(cls.__doc__ or "")
    lines = [f'<a id="{anchor}"></a>', "", f"### {title}", ""]
    if doc:
        lines += [doc, ""]
    lines += ["| Key | Type | Default | Allowed | Description |",
              "|---|---|---|---|---|"]
    for row in field_rows(cls, loc):
        lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
    return lines


# ---------------------------------------------------------------------------
# the page

INTRO = """\
# Scene files

A scene is one [TOML](https://toml.io) file that says what to simulate: the time span
and resolution (`[simulation]`), the box it happens in (`[container]`), named materials
(`[materials.NAME]`) and the objects that are filled with particles (`[[objects]]`, a
list, sampled in order). Run it with

```
sphpipe simulate SCENE.toml -o frames.h5 [--scale S] [--set key.path=value ...]
```

All quantities are SI (metres, seconds, kilograms, kelvin); the unit of each key is
given in brackets in its description, `(-)` for dimensionless numbers. z is up. A
*number* is a TOML integer or float (`30` and `30.0` are the same); a
*[number, number, number]* is an array of three numbers, an (x, y, z) vector.

The file is checked completely before anything runs. Unknown keys are errors (a typo
never goes unnoticed), numbers must lie in the ranges below, and a key without a
default is required. A bad file stops `sphpipe simulate` with exit code 2 and one
line that names the file, the key path and what was expected (every problem of the file, an unknown key first,
with the key it was probably meant to be), for example

```
error: scenes/bad.toml: objects[0].radius: Input should be greater than 0 (got -1.0)
error: scenes/bad.toml: simulation.particle_spacng: unknown key `particle_spacng` (did you mean `particle_spacing`?); 1 more: simulation.particle_spacing: required key missing
```

Besides the per-key rules in the tables, these checks need the whole scene:

- `container.min < container.max` on every axis, and for every box object
  `min < max` on every axis;
- `simulation.dt_min < simulation.dt_max`;
- every object's `material` is a key of `[materials]`, and object names are unique;
- every object lies inside the container, and at least one lattice site of it is
  not taken by an earlier object;
- a mesh file exists and can be read;
- every number is finite (`inf` only where a key says it means "never", `nan`
  nowhere), and every vector component, radius, height and mesh scale lies within
  +-1e6;
- the whole scene fits this machine's memory: particle, wall-particle and grid
  counts are estimated from the numbers before anything is sampled, and a scene
  that would need more than the machine has (or than `SPHPIPE_MEMORY_LIMIT`, e.g.
  `8G`) is refused with the estimate;
- a heat source holds wall particles or a fixed object's particles (else it would
  heat nothing), and a material with a `melting_point` can change temperature.

Particles are placed on one cubic lattice of side `simulation.particle_spacing`,
anchored at the container's lower corner; where objects overlap, the object listed
first keeps the site. A box keeps the sites whose whole lattice cell lies inside it,
other shapes the sites whose centre lies inside them.

The walls are layers of boundary particles *outside* the container: ceil(h/s) + 1
layers (3 at the default `smoothing_ratio` of 2), the first half a spacing beyond each
face, so the floor's wall particles lie between `container.min` z minus that many
spacings and `container.min` z (none above an open top). A heated floor or wall is
therefore a heat source box that reaches past the container's face, e.g.
`min = [-1, -1, -1], max = [1, 1, 0]` for the floor of a box whose `min` z is 0 (the
example at the end).
"""

OVERRIDES = """\
## Command-line overrides

Two options of `sphpipe simulate` change a scene without editing the file; the file's
text is stored unchanged in the output, together with the options used.

`--scale S` (a number > 0, default 1) is a resolution factor: the particle spacing is
*divided* by `S`. `--scale 2` halves `simulation.particle_spacing` (about 8 times the
particles in 3-D), `--scale 0.5` doubles it (an eighth of the particles). Everything
given in metres, such as the container and the objects, stays the same size.

`--set key.path=value` (repeatable, applied in order, before validation) replaces one
value. The value is parsed as a TOML value (`0.5`, `true`, `"text"`, `[1, 0, 0]`); a
bare word that is not valid TOML is taken as a string. Keys are separated by dots; an
item of a list is chosen by its index, written `objects.0` or `objects[0]`, or, for
objects, by its `name`. Tables that are missing along the path are created. The result
is validated like the file itself, so an override cannot produce an invalid scene.

```
sphpipe simulate scenes/dam_break.toml -o short.h5 --set simulation.duration=0.2
sphpipe simulate scenes/dam_break.toml -o push.h5 --set 'objects.column.velocity=[1, 0, 0]'
sphpipe simulate scenes/dam_break.toml -o push.h5 --set 'objects[0].velocity=[1, 0, 0]'
sphpipe simulate scenes/dam_break.toml -o fine.h5 --scale 2 --set materials.water.viscosity=0.001
```
"""


def render(example=EXAMPLE):
    """The whole reference page as Markdown text (ends with one newline)."""
    loc = locations()
    parts = [INTRO.rstrip("\n"), "", "## Keys", "",
             "This page is generated from `sphpipe/scene/schema.py` by "
             "`python -m sphpipe.scene.docs`; do not edit it by hand.", ""]
    for cls in schema.SECTIONS:
        parts += _section(cls, loc)
        parts.append("")
    parts += [OVERRIDES.rstrip("\n"), ""]
    text = Path(example).read_text(encoding="utf-8").rstrip("\n")
    parts += ["## Example", "", f"A complete scene, `{EXAMPLE_NAME}`:", "", "```toml", text,
              "```", ""]
    heat = HEAT_EXAMPLE.read_text(encoding="utf-8").rstrip("\n")
    parts += ["## A heat and phase-change example", "",
              f"`{HEAT_EXAMPLE_NAME}`: a rigid wax ball on a plate at 400 K melts from its "
              "foot up and runs out over the plate as liquid (tests/test_scene_docs.py runs "
              "it at `--scale 0.5` and checks that it does). The plate is the floor's wall "
              "particles, inside the heat source's box below z = 0; the material names the "
              "solid phase, the two temperatures of the change and a diffusivity, without "
              "which it could never warm up.", "", "```toml", heat, "```", ""]
    parts += _jelly_example()
    return "\n".join(parts) + "\n"


def _jelly_example():
    """The page's third example: a newcomer's own scene, run, looked at and summarised."""
    jelly = JELLY_EXAMPLE.read_text(encoding="utf-8").rstrip("\n")
    info = JELLY_INFO.rstrip("\n")
    return ["## A scene of your own: a jelly cube in a warm pool", "",
            f"`{JELLY_EXAMPLE_NAME}` is the kind of scene a new user writes first: an "
            "elastic jelly cube, 10% denser than water, dropped into a pool at 325 K over "
            "a plate at 340 K. Every key it leaves out takes the default of the tables "
            "above (the solver: `auto`, which takes `wcsph` for a scene with an elastic "
            "body).", "", "```toml", jelly, "```", "",
            "Run it end to end, then look at what happened:", "",
            "```",
            "sphpipe run scenes/jelly_pool.toml -o out/jelly",
            "sphpipe info out/jelly/jelly_pool.h5",
            "sphpipe render out/jelly/meshes -o out/jelly/side --camera side --frames 9",
            "```", "",
            "It sets one key a first scene would not: `simulation.artificial_viscosity = "
            "0`. At its default (0.1) the numerical viscosity alpha h c / 10 is 5e-3 m^2/s "
            "at this spacing, 5,000 times real water's, and the pool is a syrup: the cube, "
            "10% denser than the water, floats with its top face in the surface (on "
            "`wcsph` and `dfsph` alike; a cube 30% denser too), and, melted, stands as a "
            "liquid cube instead of spreading. Without it the cube sinks and its melt "
            "spreads over the floor (measured at `--scale 0.5`: the cube's foot 6.6 cm "
            "above the floor at 0.3 s against 12.1 cm with the default, 2 cm at 0.6 s). "
            "The pool is drawn translucent since part of a solid is under its surface "
            "(the rule: [surfaces.md](surfaces.md)), so the cube is in view without "
            "`--clip`. `sphpipe info` shows the melt: the jelly's particles are elastic "
            "in the first frame and liquid in the last (tests/test_jelly_example.py runs "
            "the scene at `--scale 0.5` and asserts both, and that the default image "
            "shows the sunk cube where `--opaque` hides it).",
            "", "![jelly_pool, frames 3, 9 and 30](images/jelly_pool.png)", "",
            "*Frames 3, 9 and 30 (t = 0.1, 0.3 and 1.0 s) of `sphpipe run "
            "scenes/jelly_pool.toml` with the defaults: the cold cube drops in; it sinks, "
            "its buried particles drawn under the pool (translucent over the whole "
            "sequence, since a solid lies under it); by 0.6 s it has melted, and by 1.0 s "
            "it has warmed to nearly the pool's temperature.*", "",
            "One run at full scale printed (`sphpipe info`):", "",
            "```", info, "```"]


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv:
        sys.stderr.write("usage: python -m sphpipe.scene.docs > docs/scene.md\n")
        return 2
    sys.stdout.write(render())
    return 0


if __name__ == "__main__":
    sys.exit(main())
