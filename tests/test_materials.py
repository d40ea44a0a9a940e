"""The model's material tables come from the scene schema's own field list: every plain
number or bool key of ``[materials.NAME]`` is a table of ``build``'s Materials by its
name, with the scene's values (so a new such key is one line in sphpipe/scene/schema.py),
and a name that is neither such a key nor a derived table raises AttributeError.
"""

import math
import tomllib

import numpy as np
import pytest

from sphpipe.scene import schema
from sphpipe.scene.load import load_scene_text
from sphpipe.sim.model import TABLE_KEYS, Materials, build

# two materials with a different value of every plain key
SCENE = """\
name = "tables"

[simulation]
duration = 0.1
particle_spacing = 0.02
artificial_viscosity = 0.2

[container]
min = [0.0, 0.0, 0.0]
max = [0.3, 0.2, 0.2]

[materials.water]
rest_density = 1000.0
gas_constant = 1000.0
viscosity = 0.001
surface_tension = 0.5
adhesion = 2.0
youngs_modulus = 2e5
poisson_ratio = 0.25
elastic_limit = 0.05
plastic_limit = 0.5
creep = 50.0
damping = 1.0
fracture_limit = 1.5
diffusivity = 1e-5
zero_energy_control = 0.25
gradient_correction = false
opacity = 0.5

[materials.jelly]
rest_density = 1200.0
gas_constant = 2000.0
phase = "elastic"
viscosity = 0.01
surface_tension = 0.1
adhesion = 5.0
youngs_modulus = 3e4
poisson_ratio = 0.4
elastic_limit = inf
plastic_limit = 2.0
creep = 10.0
damping = 3.0
fracture_limit = 2.0
diffusivity = 2e-5
zero_energy_control = 1.0
gradient_correction = true

[[objects]]
name = "pool"
shape = "box"
material = "water"
min = [0.02, 0.02, 0.02]
max = [0.10, 0.10, 0.10]

[[objects]]
name = "block"
shape = "box"
material = "jelly"
min = [0.14, 0.02, 0.02]
max = [0.22, 0.10, 0.10]
"""


def plain_keys():
    """The schema's plain number/bool keys of a material, read here on their own: a
    float, int or bool never None, less the renderer's (render_only)."""
    out = []
    for name, f in schema.Material.model_fields.items():
        extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
        if f.annotation in (bool, int, float) and f.default is not None \
                and not extra.get("render_only"):
            out.append(name)
    return out


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    loaded = load_scene_text(SCENE, tmp_path_factory.mktemp("m") / "tables.toml")
    model, _, _ = build(loaded)
    return loaded.scene, model


def test_every_plain_material_key_is_a_table_with_the_scenes_values(built):
    scene, model = built
    mats = model.materials
    names = ("water", "jelly")
    assert mats.names == names
    keys = plain_keys()
    # the keys this test was written with are among them, renamed lookups gone
    assert {"rest_density", "gas_constant", "gradient_correction", "zero_energy_control",
            "elastic_limit", "surface_tension", "diffusivity", "youngs_modulus"} <= set(keys)
    assert "opacity" not in keys and "color" not in keys and "melting_point" not in keys
    # every plain key but the derived viscosity is automatic
    assert set(TABLE_KEYS) == set(keys) - {"viscosity"}
    for key in keys:
        want = [getattr(scene.materials[n], key) for n in names]
        if key == "viscosity":  # derived, under the key's name: plus the numerical one
            sim = scene.simulation
            want = [w + scene.materials[n].rest_density * sim.artificial_viscosity * model.h
                    * math.sqrt(scene.materials[n].gas_constant) / 10.0
                    for w, n in zip(want, names)]
        table = getattr(mats, key)
        is_bool = schema.Material.model_fields[key].annotation is bool
        assert isinstance(table, np.ndarray) and table.shape == (2,), key
        assert table.dtype == (np.bool_ if is_bool else np.float64), key
        np.testing.assert_array_equal(table, want, err_msg=key)
        if key in tomllib.loads(SCENE)["materials"]["jelly"]:
            assert table[0] != table[1], f"{key}: the test scene should tell them apart"


def test_a_name_that_is_no_table_raises_attribute_error(built):
    _, model = built
    for name in ("correction", "zero_energy", "opacity", "color", "melting_point", "nope"):
        with pytest.raises(AttributeError):
            getattr(model.materials, name)
    assert not hasattr(model.materials, "correction")


def test_materials_by_hand_take_tables_by_key_and_leave_the_rest_none():
    m = Materials(names=("a",), rest_density=np.array([1.0]), viscosity=np.array([0.0]),
                  gradient_correction=np.array([True]))
    assert m.rest_density[0] == 1.0 and bool(m.gradient_correction[0])
    assert m.zero_energy_control is None and m.lame_lambda is None
    with pytest.raises(TypeError):
        Materials(names=("a",), correction=np.array([True]))
    with pytest.raises(AttributeError):
        m.correction
