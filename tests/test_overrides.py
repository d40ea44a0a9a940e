"""load_scene(path, scale=, overrides=): --scale and --set applied to a scene file."""

import pytest

from sphpipe.scene import SceneError, load_scene
from tiny_scene import TINY

BASE = TINY + """
[[objects]]
name = "drop"
shape = "sphere"
material = "water"
center = [0.2, 0.2, 0.2]
radius = 0.05
"""


@pytest.fixture
def scene(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(BASE, encoding="utf-8")
    return p


def test_no_overrides(scene):
    ld = load_scene(scene)
    assert ld.scene.simulation.duration == 0.01
    assert ld.spacing == 0.05
    assert ld.scale == 1.0 and ld.overrides == ()
    assert ld.path == scene


def test_set_simulation_duration(scene):
    ld = load_scene(scene, overrides=["simulation.duration=0.5"])
    assert ld.scene.simulation.duration == 0.5
    assert ld.overrides == ("simulation.duration=0.5",)


@pytest.mark.parametrize("key", ["objects.0.velocity", "objects.column.velocity",
                                 "objects[0].velocity"])
def test_set_object_velocity(scene, key):
    ld = load_scene(scene, overrides=[f"{key}=[1,2,3]"])
    assert ld.scene.objects[0].velocity == (1.0, 2.0, 3.0)
    assert ld.scene.objects[1].velocity == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("key", ["objects.1.radius", "objects.drop.radius", "objects[1].radius"])
def test_set_second_object_by_index_or_name(scene, key):
    ld = load_scene(scene, overrides=[f"{key}=0.04"])
    assert ld.scene.objects[1].radius == 0.04
    assert ld.scene.objects[0].name == "column"


def test_value_is_parsed_as_toml(scene):
    ld = load_scene(scene, overrides=["container.open_top=false", 'name="other"',
                                      "simulation.fps=25", "description=free_word"])
    assert ld.scene.container.open_top is False
    assert ld.scene.name == "other"
    assert ld.scene.simulation.fps == 25.0
    assert ld.scene.description == "free_word"  # a bare word is taken as a string


def test_overrides_apply_in_order(scene):
    ld = load_scene(scene, overrides=["simulation.duration=0.5", "simulation.duration=0.25"])
    assert ld.scene.simulation.duration == 0.25


@pytest.mark.parametrize("scale, spacing", [(2, 0.025), (2.0, 0.025), (0.5, 0.1), (1, 0.05)])
def test_scale_divides_particle_spacing(scene, scale, spacing):
    ld = load_scene(scene, scale=scale)
    assert ld.spacing == pytest.approx(spacing, rel=1e-12)
    assert ld.scene.simulation.particle_spacing == pytest.approx(spacing, rel=1e-12)
    assert ld.scale == float(scale)
    # nothing given in metres changes
    assert ld.scene.container.max == (0.3, 0.3, 0.3)
    assert ld.scene.objects[1].radius == 0.05


def test_scale_applies_after_a_spacing_override(scene):
    ld = load_scene(scene, scale=2, overrides=["simulation.particle_spacing=0.1"])
    assert ld.spacing == pytest.approx(0.05)


@pytest.mark.parametrize("scale", [0, -1, float("nan"), float("inf")])
def test_bad_scale_is_a_scene_error(scene, scale):
    with pytest.raises(SceneError, match="--scale"):
        load_scene(scene, scale=scale)


def test_override_creates_missing_nested_tables(tmp_path):
    # no [container] and no [materials] at all: --set builds them
    text = BASE.replace("[container]\nmin = [0.0, 0.0, 0.0]\nmax = [0.3, 0.3, 0.3]\n", "")
    text = text.replace("[materials.water]\nrest_density = 1000.0\ngas_constant = 100.0\n", "")
    assert "container" not in text and "materials" not in text
    p = tmp_path / "partial.toml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(SceneError, match="container"):
        load_scene(p)
    ld = load_scene(p, overrides=["container.min=[0, 0, 0]", "container.max=[0.3, 0.3, 0.3]",
                                  "materials.water.rest_density=1000",
                                  "materials.water.gas_constant=100"])
    assert ld.scene.container.max == (0.3, 0.3, 0.3)
    assert ld.scene.materials["water"].rest_density == 1000.0
    assert ld.scene.materials["water"].gas_constant == 100.0
    assert ld.text == text


def test_new_table_next_to_existing_ones(scene):
    ld = load_scene(scene, overrides=["materials.oil.rest_density=900",
                                      "materials.oil.gas_constant=50", "objects.drop.material=oil"])
    assert set(ld.scene.materials) == {"water", "oil"}
    assert ld.scene.objects[1].material == "oil"


def test_text_is_the_original_file(scene):
    ld = load_scene(scene, scale=2, overrides=["simulation.duration=0.5",
                                               "objects.column.velocity=[1,2,3]"])
    assert ld.text == BASE
    assert "duration = 0.01" in ld.text and "velocity" not in ld.text
    assert scene.read_text(encoding="utf-8") == BASE  # the file itself is untouched
    assert ld.overrides == ("simulation.duration=0.5", "objects.column.velocity=[1,2,3]")


@pytest.mark.parametrize("assignment, expect", [
    ("simulation.duration", "expected key.path=value"),
    ("objects..velocity=[1,2,3]", "malformed key path"),
    ("objects.nobody.velocity=[1,2,3]", "no list item named 'nobody'"),
    ("objects.7.velocity=[1,2,3]", "out of range"),
    ("name.first=x", "does not name a table or list"),
    ("simulation.duration=-1", "simulation.duration"),
    ("simulation.bogus=1", "simulation.bogus"),
    ("objects.column.velocity=[1,2]", "objects[0].velocity"),
])
def test_bad_override_is_a_one_line_scene_error(scene, assignment, expect):
    with pytest.raises(SceneError) as e:
        load_scene(scene, overrides=[assignment])
    msg = str(e.value)
    assert expect in msg
    assert "\n" not in msg


@pytest.mark.parametrize("assignment, expect", [
    # a name no item has: the nearest name, else every name
    ("objects.cubee.velocity=[0,0,-1]", "no list item named 'cubee' (did you mean 'cube'?)"),
    ("objects.nobody.velocity=[0,0,-1]", "no list item named 'nobody' (expected one of: "
                                         "cube, drop)"),
    # a key the scene's schema does not have, at any depth: the nearest key
    ("simulaton.duration=1",
     "simulaton: unknown key `simulaton` (did you mean `simulation`?)"),
    ("simulation.durration=1",
     "simulation.durration: unknown key `durration` (did you mean `duration`?)"),
    ("materials.water.rest_densty=900",
     "materials.water.rest_densty: unknown key `rest_densty` (did you mean `rest_density`?)"),
    # an object's keys are its shape's: drop is a sphere, cube a box
    ("objects.drop.radus=0.1", "objects[1].radus: unknown key `radus` (did you mean `radius`?)"),
    ("objects[0].mni=[0,0,0]", "objects[0].mni: unknown key `mni` (did you mean `min`?)"),
])
def test_a_misspelt_override_names_the_nearest_known_one(tmp_path, assignment, expect):
    p = tmp_path / "cube.toml"
    p.write_text(BASE.replace('name = "column"', 'name = "cube"'), encoding="utf-8")
    with pytest.raises(SceneError) as e:
        load_scene(p, overrides=[assignment])
    assert str(e.value) == f"{p}: --set {assignment}: {expect}"


def test_a_misspelt_key_in_the_file_still_names_the_nearest_one(tmp_path):
    # the scene file's own keys go through the same suggestion as --set's
    p = tmp_path / "typo.toml"
    p.write_text(BASE.replace('name = "drop"', 'name = "drop"\nradus = 0.1'), encoding="utf-8")
    with pytest.raises(SceneError) as e:
        load_scene(p)
    assert str(e.value) == (f"{p}: objects[1].radus: unknown key `radus` (did you mean "
                            f"`radius`?)")
