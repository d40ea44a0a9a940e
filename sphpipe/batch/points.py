"""The points of a batch: one scene per point, a sweep's grid product, a sweep file.

A point is one run of the full pipeline in a folder of its own: a scene file, the
``--set`` assignments that make it (the sweep's base assignments, then its grid values),
and the grid values for the index. Grid values are TOML values, as ``--set`` takes them
(a bare word is a string).
"""

import dataclasses
import itertools
import json
import math
import os
import re
import tomllib

from ..scene.load import parse_value


class BatchError(ValueError):
    """A sweep, a grid or a cluster option is invalid; ``str(err)`` is one line."""


@dataclasses.dataclass(frozen=True)
class Point:
    """One run of a batch: ``name`` (its folder in the batch's output folder), ``scene``
    (the scene file), ``overrides`` (``key.path=value`` texts, applied in order),
    ``values`` ({key path: value} of a sweep's grid; empty for a scene of a batch)."""

    name: str
    scene: str
    overrides: tuple = ()
    values: dict = dataclasses.field(default_factory=dict)

    @property
    def stem(self):
        return os.path.splitext(os.path.basename(self.scene))[0]


def split_values(text):
    """'v1,v2,...' into item texts, commas inside brackets, braces or quotes kept:
    '[1, 2],[3, 4]' gives two items."""
    items, depth, quote, cur = [], 0, None, ""
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            items.append(cur.strip())
            cur = ""
            continue
        cur += ch
    items.append(cur.strip())
    return items


def parse_grid(text):
    """``key.path=v1,v2,...`` (the --grid option) into (key, [values])."""
    key, eq, rest = text.partition("=")
    key = key.strip()
    if not eq or not key or not rest.strip():
        raise BatchError(f"--grid {text}: expected key.path=value1,value2,... "
                         "(e.g. --grid materials.wax.melting_point=310,320)")
    items = split_values(rest)
    if any(not t for t in items):
        raise BatchError(f"--grid {text}: an empty value between commas")
    return key, [parse_value(t) for t in items]


def toml_text(value):
    """A grid value as --set text (JSON's numbers, strings, booleans and arrays are TOML's)."""
    if isinstance(value, float) and not math.isfinite(value):
        return {math.inf: "inf", -math.inf: "-inf"}.get(value, "nan")
    return json.dumps(value)


def _label(value):
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "-".join(_label(v) for v in value)
    return str(value)


def _safe(text):
    """A folder-name piece: letters, digits and . _ = + - kept, anything else '-'."""
    return re.sub(r"[^A-Za-z0-9._=+-]", "-", text)


def _short_keys(keys):
    """For each key path, its shortest dotted suffix that no other key ends with:
    materials.wax.melting_point and materials.ice.melting_point give wax.melting_point
    and ice.melting_point; objects.0.velocity beside them stays velocity."""
    parts = {k: k.split(".") for k in keys}
    short = {}
    for k, p in parts.items():
        for n in range(1, len(p) + 1):
            if all(q[-n:] != p[-n:] for j, q in parts.items() if j != k):
                short[k] = ".".join(p[-n:])
                break
        else:
            short[k] = k
    return short


def grid_points(scene, grid, overrides=()):
    """The product of ``grid`` [(key path, [values])] over ``scene``: a Point per
    combination, in the grid's order (the last key varying fastest), named from its
    values (``melting_point=310_solver=dfsph``)."""
    if not grid:
        raise BatchError("a sweep needs at least one --grid key.path=v1,v2,... (or a sweep "
                         "file with a [grid] table)")
    keys = [k for k, _ in grid]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise BatchError(f"--grid {dup}: given twice; give its values in one --grid")
    for k, values in grid:
        if not values:
            raise BatchError(f"--grid {k}: no values")
    short = _short_keys(keys)
    points = []
    for combo in itertools.product(*(v for _, v in grid)):
        name = "_".join(_safe(f"{short[k]}={_label(v)}") for k, v in zip(keys, combo))
        sets = tuple(overrides) + tuple(f"{k}={toml_text(v)}" for k, v in zip(keys, combo))
        points.append(Point(name=name, scene=str(scene), overrides=sets,
                            values=dict(zip(keys, combo))))
    names = [p.name for p in points]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise BatchError(f"two grid points would share the folder {dup}: give values that "
                         "differ as text")
    return points


def scene_points(scenes, overrides=()):
    """A Point per scene file, named after the file (the folders `make scenes` made)."""
    points = [Point(name=_safe(os.path.splitext(os.path.basename(str(s)))[0]), scene=str(s),
                    overrides=tuple(overrides)) for s in scenes]
    names = [p.name for p in points]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise BatchError(f"two scenes are named {dup}: their folders would be the same")
    return points


SWEEP_KEYS = {"scene": "the scene file, relative to the sweep file",
              "scale": "resolution factor of every point (--scale)",
              "set": "list of key.path=value assignments for every point (--set)",
              "grid": "table of key path = [values]: the points are their product"}


def read_sweep_file(path):
    """A sweep file (TOML): ``scene`` (relative to the sweep file), ``scale``, ``set``
    (a list of assignments) and a ``[grid]`` table of key path = [values]. Returns
    dict(scene, scale, overrides, grid). Errors: one line naming the file and the key."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as e:
        raise BatchError(f"{path}: cannot read sweep file ({e.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise BatchError(f"{path}: not valid TOML: {e}") from None
    for k in data:
        if k not in SWEEP_KEYS:
            raise BatchError(f"{path}: unknown key `{k}` (a sweep file has "
                             f"{', '.join(SWEEP_KEYS)})")
    scene = data.get("scene")
    if not isinstance(scene, str) or not scene:
        raise BatchError(f"{path}: scene: expected the scene file's path (a string)")
    scale = data.get("scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not scale > 0:
        raise BatchError(f"{path}: scale: expected a number greater than 0, got {scale!r}")
    sets = data.get("set", [])
    if not isinstance(sets, list) or not all(isinstance(s, str) and "=" in s for s in sets):
        raise BatchError(f"{path}: set: expected a list of \"key.path=value\" strings")
    grid = data.get("grid")
    if not isinstance(grid, dict) or not grid:
        raise BatchError(f"{path}: grid: expected a table of key path = [values]")
    out = []
    for k, v in _flatten(grid):
        if not isinstance(v, list) or not v:
            raise BatchError(f"{path}: grid.{k}: expected a non-empty list of values")
        out.append((k, v))
    base = os.path.dirname(os.path.abspath(path))
    return dict(scene=os.path.normpath(os.path.join(base, scene)), scale=float(scale),
                overrides=tuple(sets), grid=out)


def _flatten(table, prefix=""):
    """[(dotted key path, leaf)] of a TOML table: `materials.wax.melting_point = [..]`
    written bare in [grid] is a nested table to TOML, the same key path to us."""
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            yield from _flatten(v, f"{key}.")
        else:
            yield key, v
