"""Bad scene files through the real command line: exit 2, one line naming file and key.

Every case runs ``python -m sphpipe.cli simulate SCENE -o OUT`` in a child process and
checks the contract of a bad scene: exit status 2, exactly one line on stderr that
names the scene file and the key path, no traceback anywhere, and no output file.
The scenes are small variations of one tiny valid scene, so nothing heavy runs.
"""

import os
import subprocess
import sys

import pytest

from sphpipe.scene import load_scene
from tiny_scene import TINY

BASE = TINY

OBJECT = BASE[BASE.index("[[objects]]"):]

MESH = BASE.replace('shape = "box"', 'shape = "mesh"\nfile = "missing_mesh.obj"').replace(
    "min = [0.0, 0.0, 0.0]\nmax = [0.15, 0.15, 0.15]\n", "")


def _sub(old, new):
    assert BASE.count(old) >= 1, old
    return BASE.replace(old, new)


def _line_of(text, needle):
    return text.splitlines().index(needle) + 1


BAD_TOML = _sub("fps = 100", "fps = = 100")

# id: (scene text or None for no file, extra CLI args, substrings the line must hold
#      besides the scene path, known bug in another file that keeps the line from
#      naming the file or key (None if it does))
CASES = {
    "unknown-top-level-key": (_sub('name = "tiny"', 'name = "tiny"\ncolour = "red"'), [],
                              ["colour"], None),
    "unknown-key-in-simulation": (_sub("fps = 100", "fps = 100\nspeed = 3"), [],
                                  ["simulation.speed"], None),
    "unknown-key-in-material": (_sub("gas_constant = 100.0", "gas_constant = 100.0\nfoo = 1"), [],
                                ["materials.water.foo"], None),
    "unknown-key-in-object": (BASE + "radius = 1.0\n", [], ["objects[0].radius"], None),
    "string-for-number": (_sub("particle_spacing = 0.05", 'particle_spacing = "fine"'), [],
                          ["simulation.particle_spacing", "number"], None),
    "negative-spacing": (_sub("particle_spacing = 0.05", "particle_spacing = -0.05"), [],
                         ["simulation.particle_spacing", "greater than 0"], None),
    "zero-rest-density": (_sub("rest_density = 1000.0", "rest_density = 0.0"), [],
                          ["materials.water.rest_density", "greater than 0"], None),
    "object-outside-container": (_sub("max = [0.15, 0.15, 0.15]", "max = [0.15, 0.15, 0.5]"), [],
                                 ["objects[0]", "inside the container"], None),
    "unknown-material": (_sub('material = "water"', 'material = "oil"'), [],
                         ["objects[0].material", "oil"], None),
    "duplicate-object-name": (BASE + "\n" + OBJECT, [], ["objects[1].name", "column"], None),
    "box-min-above-max": (_sub("max = [0.15, 0.15, 0.15]", "max = [0.15, -0.1, 0.15]"), [],
                          ["objects[0]", "min < max"], None),
    "container-min-above-max": (_sub("max = [0.3, 0.3, 0.3]", "max = [0.3, 0.3, -0.3]"), [],
                                ["container", "min < max"], None),
    "invalid-toml": (BAD_TOML, [], ["TOML", f"line {_line_of(BAD_TOML, 'fps = = 100')}"], None),
    "missing-scene-file": (None, [], [], None),
    "missing-mesh-file": (MESH, [], ["objects[0].file", "missing_mesh.obj"], None),
    "set-malformed-key-path": (BASE, ["--set", "objects..velocity=[1,2,3]"],
                               ["objects..velocity"], None),
    "set-unknown-list-item": (BASE, ["--set", "objects.nobody.velocity=[1,2,3]"],
                              ["objects.nobody.velocity"], None),
    "boolean-for-number": (_sub("particle_spacing = 0.05", "particle_spacing = true"), [],
                           ["simulation.particle_spacing", "number"], None),
    "set-invalid-value": (BASE, ["--set", "simulation.particle_spacing=-0.05"],
                          ["simulation.particle_spacing", "greater than 0"], None),
    "set-wrong-vector-length": (BASE, ["--set", "objects.column.velocity=[1,2]"],
                                ["objects[0].velocity"], None),
    # issue 18: heat settings that silently did nothing (exit 0, temperatures unchanged)
    "heat-source-around-a-free-object": (
        BASE + '\n[[heat_sources]]\nname = "lamp"\nmin = [0.01, 0.01, 0.01]\n'
               'max = [0.14, 0.14, 0.14]\ntemperature = 400.0\n', [],
        ["heat_sources[0] ('lamp')", "would heat nothing"], None),
    "heat-plate-inside-the-container": (
        BASE + '\n[[heat_sources]]\nname = "plate"\nmin = [0.0, 0.0, 0.2]\n'
               'max = [0.3, 0.3, 0.25]\ntemperature = 400.0\n', [],
        ["heat_sources[0] ('plate')", "would heat nothing"], None),
    "melting-point-without-diffusivity": (
        _sub('gas_constant = 100.0', 'gas_constant = 100.0\nphase = "elastic"\n'
                                     'melting_point = 280.0'), [],
        ["materials.water.diffusivity", "never melts"], None),
    # refused by the build (the memory estimate: 0.1 mm spacing in a 0.3 m box is 3e10
    # particles); the output's folders must not be made first
    "too-many-particles": (_sub("particle_spacing = 0.05", "particle_spacing = 0.0001"), [],
                           ["the scene needs about", "particles", "this machine has"], None),
    "unknown-colour": (_sub('gas_constant = 100.0', 'gas_constant = 100.0\ncolor = "blurple"'),
                       [], ["materials.water.color", "blurple", "not a colour"], None),
    "opacity-above-one": (_sub('gas_constant = 100.0', 'gas_constant = 100.0\nopacity = 1.5'),
                          [], ["materials.water.opacity", "less than or equal to 1"], None),
    "scale-zero": (BASE, ["--scale", "0"], ["--scale"], None),
    "scale-negative": (BASE, ["--scale", "-1"], ["--scale"], None),
}


def _run(args, cwd):
    return subprocess.run([sys.executable, "-m", "sphpipe.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120, env=dict(os.environ))


def _check_one_line_error(r, must_hold):
    """Exit 2, one non-empty stderr line, no traceback, nothing on stdout; the line."""
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout, r.stderr
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].strip(), f"expected one line on stderr, got {lines!r}"
    assert r.stdout == ""
    line = lines[0]
    return line, [s for s in must_hold if s not in line]


def test_base_scene_is_valid(tmp_path):
    """The cases below differ from a scene that loads and builds, so each fails for its own reason."""
    from sphpipe.sim.model import build

    p = tmp_path / "base.toml"
    p.write_text(BASE, encoding="utf-8")
    model, state, walls = build(load_scene(p))
    assert state.n > 0


@pytest.mark.parametrize("case", list(CASES))
def test_bad_scene_fails_with_one_line(tmp_path, case):
    text, extra, keys, known_bug = CASES[case]
    scene = tmp_path / f"{case}.toml"
    if text is not None:
        scene.write_text(text, encoding="utf-8")
    out = tmp_path / "new" / "folder" / "out.h5"
    before = sorted(os.listdir(tmp_path))
    r = _run(["simulate", str(scene), "-o", str(out), "--no-progress", *extra], tmp_path)
    line, missing = _check_one_line_error(r, [str(scene), *keys])
    assert not out.exists(), "the output file must not be created for a bad scene"
    assert not (tmp_path / "new").exists(), "nor its folder (issue 18: it was made first)"
    assert sorted(os.listdir(tmp_path)) == before, "nothing may be written for a bad scene"
    if known_bug:
        if missing:
            pytest.xfail(f"known bug ({known_bug}); the line lacks {missing}: {line}")
        pytest.fail(f"the line now names file and key ({line}); drop the known-bug note of {case}")
    assert not missing, f"the error line lacks {missing}: {line}"


def test_info_on_a_file_that_is_not_hdf5(tmp_path):
    f = tmp_path / "notes.h5"
    f.write_text("not a frame file\n", encoding="utf-8")
    r = _run(["info", str(f)], tmp_path)
    line, missing = _check_one_line_error(r, [str(f), "HDF5"])
    assert not missing, line


def test_info_on_an_hdf5_file_that_is_not_a_frame_file(tmp_path):
    h5py = pytest.importorskip("h5py")
    f = tmp_path / "other.h5"
    with h5py.File(f, "w") as h:
        h.attrs["format"] = "something-else"
    r = _run(["info", str(f)], tmp_path)
    line, missing = _check_one_line_error(r, [str(f), "not a sphpipe frame file"])
    assert not missing, line


def test_info_on_a_missing_file(tmp_path):
    f = tmp_path / "nothing.h5"
    r = _run(["info", str(f)], tmp_path)
    line, missing = _check_one_line_error(r, [str(f)])
    assert not missing, line
    assert not f.exists()
