"""Reading a scene file: TOML parse, command-line overrides, validation, cross checks.

Every failure raises :class:`SceneError` whose message is one line naming the file,
the key path and what was expected, e.g.::

    scenes/bad.toml: objects[0].radius: Input should be greater than 0 (got -1.0)
"""

import dataclasses
import math
import tomllib
from pathlib import Path

from pydantic import ValidationError

from . import schema
from .schema import Scene

# the table each key path lands in (its allowed keys are that class's fields)
_SECTIONS = {"simulation": schema.Simulation, "container": schema.Container,
             "materials": schema.Material, "heat": schema.HeatSettings,
             "heat_sources": schema.HeatSource, "emitters": schema.Emitter,
             "render": schema.Render}
_SHAPES = {"box": schema.BoxObject, "sphere": schema.SphereObject,
           "cylinder": schema.CylinderObject, "mesh": schema.MeshObject}
# the sections whose tables sit one level down: materials by name, the lists by index
_ITEMS = ("materials", "heat_sources", "emitters")


def _table_at(loc):
    """The schema class of the table at key path ``loc`` (pydantic's loc of a key in
    it, without the key), or None."""
    if not loc:
        return Scene
    head = loc[0]
    if head == "objects":
        # pydantic's loc names the shape tag after the index: ("objects", 0, "box")
        return _SHAPES.get(loc[2]) if len(loc) == 3 and isinstance(loc[2], str) else None
    depth = 2 if head in _ITEMS else 1  # deeper: a table inside one (a schedule)
    return _SECTIONS.get(head) if len(loc) == depth else None


def _suggest(word, choices, quote="`"):
    """What to add to a message about an unknown ``word``: the nearest of ``choices``
    (difflib, ratio 0.6 or more) as ' (did you mean `x`?)', else every choice as
    ' (expected one of: a, b)', or '' without choices."""
    import difflib

    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    if close:
        return f" (did you mean {quote}{close[0]}{quote}?)"
    return f" (expected one of: {', '.join(choices)})" if choices else ""


def _unknown_key(loc):
    """'unknown key `k` (did you mean `x`?)' for the last key of ``loc`` (pydantic's loc
    form) when its table (_table_at) is known and has no such key, with the nearest of
    the keys it has; None when the table has it or is not known."""
    key, cls = str(loc[-1]), _table_at(tuple(loc[:-1]))
    if cls is None or key in cls.model_fields:
        return None
    return f"unknown key `{key}`{_suggest(key, sorted(cls.model_fields))}"


def _describe(err):
    """(key path, plain words) of one pydantic error."""
    loc, kind = err["loc"], err["type"]
    where = _fmt_loc(loc)
    if kind == "extra_forbidden":
        return where, _unknown_key(loc) or f"unknown key `{loc[-1]}`"
    if kind == "missing":
        return where, "required key missing"
    if kind == "union_tag_invalid":
        ctx = err.get("ctx", {})
        tags = str(ctx.get("expected_tags", "")).replace("'", "")
        disc = str(ctx.get("discriminator", "shape")).strip("'")
        return (f"{where}.{disc}", f"unknown {disc} '{ctx.get('tag')}' (expected one of "
                                   f"{tags})")
    if kind == "union_tag_not_found":
        return f"{where}.shape", "required key missing (one of box, sphere, cylinder, mesh)"
    if kind == "literal_error":
        return where, (f"expected {err.get('ctx', {}).get('expected', '')} "
                       f"(got {err.get('input')!r})")
    got = f" (got {err['input']!r})" if not isinstance(err.get("input"), dict) else ""
    return where, f"{err['msg']}{got}"


class SceneError(ValueError):
    """A scene file or override is invalid; ``str(err)`` is one line for the user,
    whatever the input: line breaks in names, paths or values are escaped, and a message
    longer than MAX_LENGTH (a 100,000-element vector quoted back) is shortened in the
    middle."""

    MAX_LENGTH = 400

    def __init__(self, message):
        text = str(message).replace("\r", "\\r").replace("\n", "\\n")
        if len(text) > self.MAX_LENGTH:
            text = f"{text[:300]} ... {text[-(self.MAX_LENGTH - 305):]}"
        super().__init__(text)


@dataclasses.dataclass(frozen=True)
class LoadedScene:
    """A validated scene with where it came from.

    Attributes
    ----------
    scene : the validated :class:`Scene`, overrides and ``scale`` applied.
    text : the scene file's full text, as stored in the output file.
    path : the scene file.
    scale : resolution factor; the particle spacing was divided by it.
    overrides : the ``key.path=value`` strings applied, in order.
    """

    scene: Scene
    text: str
    path: Path
    scale: float = 1.0
    overrides: tuple[str, ...] = ()

    @property
    def spacing(self):
        return self.scene.simulation.particle_spacing

    def resolve(self, relative):
        """A path named in the scene, relative to the scene file's folder."""
        p = Path(relative)
        return p if p.is_absolute() else (self.path.parent / p)


def _fmt_loc(loc):
    out = ""
    for i, part in enumerate(loc):
        if isinstance(part, int):
            out += f"[{part}]"
        elif i > 0 and isinstance(loc[i - 1], int) and part in ("box", "sphere", "cylinder", "mesh"):
            continue  # pydantic's discriminated-union tag, not a key the user wrote
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def _problems(errors):
    """Every problem of a file in one line: the first in full (an unknown key first: next
    to a missing one it is most likely the typo), then the rest by key path."""
    errors = sorted(errors, key=lambda e: e["type"] != "extra_forbidden")
    where, what = _describe(errors[0])
    line = f"{where}: {what}"
    if len(errors) > 1:
        rest = [_describe(e) for e in errors[1:]]
        line += f"; {len(rest)} more: " + "; ".join(f"{w}: {m}" for w, m in rest)
    return line


def parse_value(text):
    """The value of ``text`` read as TOML (``0.5``, ``"water"``, ``[1, 2]``, ``true``), or
    ``text`` itself, a string, when it is not TOML (a bare word)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: take it as a string


def _split_key(key):
    parts = []
    for piece in key.replace("]", "").replace("[", ".").split("."):
        if piece == "":
            raise ValueError
        parts.append(int(piece) if piece.isdigit() else piece)
    return parts


def apply_override(data, assignment):
    """Apply ``key.path=value`` to the raw scene dict (value parsed as TOML).

    List items are addressed by index (``objects.0.velocity`` or ``objects[0].velocity``)
    or, for objects, by their ``name`` (``objects.column.velocity``). A key the schema
    does not have where the schema is known, or a name no item has, is a SceneError
    with the nearest known one (``did you mean``), or the known ones.
    """
    if "=" not in assignment:
        raise SceneError(f"--set {assignment}: expected key.path=value")
    key, _, text = assignment.partition("=")
    try:
        parts = _split_key(key.strip())
    except ValueError:
        raise SceneError(f"--set {assignment}: malformed key path '{key}'") from None
    node, loc = data, []  # loc: the path so far as pydantic writes it (_table_at)
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        if isinstance(node, list):
            if isinstance(part, str):
                names = [o.get("name") if isinstance(o, dict) else None for o in node]
                if part not in names:
                    hint = _suggest(part, [n for n in names if isinstance(n, str)], "'")
                    raise SceneError(f"--set {assignment}: no list item named '{part}'{hint}")
                part = names.index(part)
            if not 0 <= part < len(node):
                raise SceneError(f"--set {assignment}: index {part} out of range (list has {len(node)})")
        elif isinstance(node, dict):
            unknown = _unknown_key(loc + [part])
            if unknown:
                raise SceneError(f"--set {assignment}: {_fmt_loc(loc + [part])}: {unknown}")
            if not last and part not in node:
                node[part] = {}
        else:
            raise SceneError(f"--set {assignment}: '{key}' does not name a table or list")
        if last:
            node[part] = parse_value(text.strip())
        else:
            node = node[part]
            loc.append(part)
            if loc[0] == "objects" and len(loc) == 2 and isinstance(node, dict):
                loc.append(str(node.get("shape")))  # the object's table is its shape's


def _check_name_and_material(scene, where, item, seen):
    """An object's or emitter's name unique among both, and its material defined."""
    if item.name in seen:
        raise SceneError(f"{where}.name: expected a name unique among objects and "
                         f"emitters, '{item.name}' is used twice")
    seen.add(item.name)
    if item.material not in scene.materials:
        raise SceneError(f"{where}.material: expected one of {sorted(scene.materials)}, "
                         f"got '{item.material}'")
    return scene.materials[item.material]


def _cross_check(scene, path):
    c = scene.container
    for k in range(3):
        if not c.min[k] < c.max[k]:
            raise SceneError(f"{path}: container: expected min < max on every axis, "
                             f"got min={list(c.min)} max={list(c.max)}")
    sim = scene.simulation
    if not sim.dt_min < sim.dt_max:
        raise SceneError(f"{path}: simulation.dt_min: expected less than dt_max ({sim.dt_max}), "
                         f"got {sim.dt_min}")
    if sim.elasticity in ("implicit", "corotated") and sim.solver == "wcsph":
        raise SceneError(f"{path}: simulation.elasticity: \"{sim.elasticity}\" is a part of "
                         f"the dfsph step; expected solver = \"dfsph\" or \"auto\" with it, "
                         f"got solver = \"wcsph\"")
    if sim.elasticity == "corotated":
        for name, m in scene.materials.items():
            if m.elastic_limit != float("inf"):
                raise SceneError(f"{path}: materials.{name}.elastic_limit: corotated "
                                 f"elasticity models no plasticity; expected no "
                                 f"elastic_limit with simulation.elasticity = \"corotated\", "
                                 f"got {m.elastic_limit}")
    seen = set()
    for i, obj in enumerate(scene.objects):
        mat = _check_name_and_material(scene, f"{path}: objects[{i}]", obj, seen)
        names = [o.name for o in scene.objects]
        for other in obj.bonded_to:
            if other not in names or other == obj.name:
                raise SceneError(f"{path}: objects[{i}].bonded_to: expected names of other "
                                 f"objects, got '{other}'")
            o = scene.objects[names.index(other)]
            if mat.phase == "liquid" or scene.materials[o.material].phase == "liquid":
                raise SceneError(f"{path}: objects[{i}].bonded_to: expected solid (elastic or "
                                 f"rigid) objects on both sides, '{obj.name}' and '{other}'")
        if obj.release_time > 0 and (obj.fixed or obj.clamp is not None or obj.path is not None):
            raise SceneError(f"{path}: objects[{i}].release_time: expected an object that is "
                             "free after its release, not fixed, clamped or on a path")
        if obj.path is not None:
            if mat.phase != "rigid":
                raise SceneError(f"{path}: objects[{i}].path: expected a rigid material for a "
                                 f"kinematic object, '{obj.material}' is {mat.phase}")
            times = [key[0] for key in obj.path]
            if any(b <= a for a, b in zip(times, times[1:])):
                raise SceneError(f"{path}: objects[{i}].path: expected increasing key times, "
                                 f"got {times}")
            if obj.bonded_to or obj.fixed:
                raise SceneError(f"{path}: objects[{i}].path: a kinematic object cannot also "
                                 "be fixed or bonded_to others")
        if obj.shape == "box":
            for k in range(3):
                if not obj.min[k] < obj.max[k]:
                    raise SceneError(f"{path}: objects[{i}]: expected min < max on every axis, "
                                     f"got min={list(obj.min)} max={list(obj.max)}")
    for i, em in enumerate(scene.emitters):
        where = f"{path}: emitters[{i}]"
        mat = _check_name_and_material(scene, where, em, seen)
        if math.hypot(*em.velocity) <= 0.0:
            raise SceneError(f"{where}.velocity: expected a non-zero jet velocity")
        if not em.start < em.stop:
            raise SceneError(f"{where}.stop: expected later than start ({em.start}), "
                             f"got {em.stop}")
        if mat.phase != "liquid" and mat.melting_point is None:
            raise SceneError(f"{where}.material: expected a liquid, or a material with a "
                             f"melting_point; '{em.material}' is always {mat.phase}")
        if mat.melting_point is not None and em.temperature < mat.melting_point:
            raise SceneError(f"{where}.temperature: expected liquid, at least the melting "
                             f"point of '{em.material}' ({mat.melting_point} K), got "
                             f"{em.temperature}")
        for k in range(3):
            if not c.min[k] < em.center[k] < c.max[k]:
                raise SceneError(f"{where}.center: expected inside the container "
                                 f"{list(c.min)}..{list(c.max)}, got {list(em.center)}")
    for name, mat in scene.materials.items():
        if mat.solidification_point is not None and mat.melting_point is None:
            raise SceneError(f"{path}: materials.{name}.solidification_point: expected "
                             "melting_point too")
        if mat.melting_point is not None:
            if mat.phase == "liquid":
                raise SceneError(f"{path}: materials.{name}.phase: expected 'elastic' or "
                                 "'rigid' (the state below the solidification point) for a "
                                 "material with a melting_point")
            t_solid = (mat.solidification_point if mat.solidification_point is not None
                       else mat.melting_point)
            if t_solid > mat.melting_point:
                raise SceneError(f"{path}: materials.{name}.solidification_point: expected at "
                                 f"most melting_point ({mat.melting_point}), got {t_solid}")
        for field in ("rest_density", "gas_constant"):
            if not math.isfinite(getattr(mat, field)):
                raise SceneError(f"{path}: materials.{name}.{field}: expected a finite number")


def load_scene(path, scale=1.0, overrides=()):
    """Read, override, validate and cross-check a scene file.

    Parameters
    ----------
    path : str or Path, the TOML scene file.
    scale : float > 0, resolution factor: the particle spacing is divided by it
        (2 gives 8x the particles in 3-D, 0.5 an eighth).
    overrides : iterable of ``key.path=value`` strings, applied before validation.

    Returns
    -------
    LoadedScene

    Raises
    ------
    SceneError : one line naming the file, the key path and what was expected.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")  # verbatim: line endings kept
    except OSError as e:
        raise SceneError(f"{path}: cannot read scene file ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise SceneError(f"{path}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    return load_scene_text(text, path, scale, overrides)


def load_scene_text(text, path, scale=1.0, overrides=()):
    """:func:`load_scene` of a scene's ``text`` (as stored in a frame file or checkpoint);
    ``path`` is where it came from, for messages and the files it names."""
    path = Path(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{path}: not valid TOML: {e}") from None
    overrides = tuple(overrides)
    for assignment in overrides:
        try:
            apply_override(data, assignment)
        except SceneError as e:
            raise SceneError(f"{path}: {e}") from None
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
        raise SceneError(f"{path}: --scale: expected a number greater than 0, got {scale}")
    try:
        scene = Scene.model_validate(data)
    except ValidationError as e:
        raise SceneError(f"{path}: {_problems(e.errors())}") from None
    _cross_check(scene, path)
    if scale != 1.0:
        data.setdefault("simulation", {})["particle_spacing"] = (
            scene.simulation.particle_spacing / scale)
        try:  # validate again so the scaled spacing meets the schema's range too
            scene = Scene.model_validate(data)
        except ValidationError as e:
            err = e.errors()[0]
            raise SceneError(f"{path}: --scale {scale}: {_fmt_loc(err['loc'])}: {err['msg']} "
                             f"(got {err['input']!r})") from None
    return LoadedScene(scene=scene, text=text, path=path, scale=float(scale), overrides=overrides)
