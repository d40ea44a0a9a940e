"""The committed scene reference page is exactly what the generator makes from the schema."""

import subprocess
import sys
from pathlib import Path

import pytest

from sphpipe.scene import docs, schema

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "scene.md"
REGEN = "regenerate it with `make docs` (python -m sphpipe.scene.docs > docs/scene.md)"


@pytest.fixture(scope="module")
def page():
    return PAGE.read_text(encoding="utf-8")


def _section(text, cls):
    """The part of the page from the heading of ``cls`` up to the next heading."""
    heading = f"### {docs.section_title(cls)}\n"
    assert text.count(heading) == 1, f"no single section '{heading.strip()}' in docs/scene.md"
    body = text.split(heading, 1)[1]
    return body.split("\n#", 1)[0]


def test_committed_page_is_generated(page):
    assert page == docs.render(), f"docs/scene.md is out of date; {REGEN}"


def test_module_runs_and_prints_the_page(page):
    r = subprocess.run([sys.executable, "-m", "sphpipe.scene.docs"], capture_output=True,
                       text=True, cwd=ROOT, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout == page, f"`python -m sphpipe.scene.docs` differs from docs/scene.md; {REGEN}"


@pytest.mark.parametrize("cls", schema.SECTIONS, ids=lambda c: c.__name__)
def test_every_field_is_documented(page, cls):
    sec = _section(page, cls)
    for name, f in cls.model_fields.items():
        rows = [ln for ln in sec.splitlines() if ln.startswith(f"| `{name}` |")]
        assert len(rows) == 1, f"{cls.__name__}.{name} has no row in its section of docs/scene.md"
        row = rows[0]
        if f.description:
            assert f.description.replace("|", "\\|") in row, f"{cls.__name__}.{name}: description"
        if f.is_required():
            assert "| required |" in row, f"{cls.__name__}.{name}: should say required"
        else:
            assert "| required |" not in row, f"{cls.__name__}.{name}: has a default"


@pytest.mark.parametrize("cls", schema.SECTIONS, ids=lambda c: c.__name__)
def test_an_optional_key_says_what_leaving_it_out_does(page, cls):
    """A key whose default is None says in the Default column what its absence means
    (often a value that depends on other keys: body_pressure is 1 with a melting_point),
    never a bare 'not set'."""
    sec = _section(page, cls)
    for name, f in cls.model_fields.items():
        if f.is_required() or f.get_default(call_default_factory=True) is not None:
            continue
        text = (f.json_schema_extra or {}).get("default_text")
        assert text, f"{cls.__name__}.{name}: no default_text"
        row = next(ln for ln in sec.splitlines() if ln.startswith(f"| `{name}` |"))
        assert row.split(" | ")[2] == text, f"{cls.__name__}.{name}: {row}"


def test_ranges_defaults_and_literals_are_shown(page):
    sim = _section(page, schema.Simulation)
    row = next(ln for ln in sim.splitlines() if ln.startswith("| `particle_spacing` |"))
    assert "> 0" in row and "<= 10" in row and "required" in row
    row = next(ln for ln in sim.splitlines() if ln.startswith("| `smoothing_ratio` |"))
    assert ">= 1.5" in row and "`2.0`" in row
    row = next(ln for ln in sim.splitlines() if ln.startswith("| `gravity` |"))
    assert "`[0.0, 0.0, -9.81]`" in row
    cyl = _section(page, schema.CylinderObject)
    row = next(ln for ln in cyl.splitlines() if ln.startswith("| `axis` |"))
    assert '`"x"`, `"y"`, `"z"`' in row and '`"z"`' in row
    assert 'shape = "cylinder"' in docs.section_title(schema.CylinderObject)


def test_page_has_intro_overrides_and_example(page):
    assert page.startswith("# Scene files\n")
    assert "--scale" in page and "divided" in page
    assert "--set key.path=value" in page and "objects[0]" in page and "objects.column" in page
    example = (ROOT / "scenes" / "dam_break.toml").read_text(encoding="utf-8")
    assert "```toml\n" + example.rstrip("\n") + "\n```" in page


def test_the_heat_example_in_the_docs_does_what_it_says(tmp_path):
    """docs/scene.md's heat and phase-change example (scenes/wax_ball_hot_plate.toml,
    included verbatim) at --scale 0.5 (81 particles, 1.5 s): the ball starts all rigid;
    it melts from the foot up (while both phases are present, the liquid lies lower than
    what is still rigid); it ends all liquid, run out over the plate into a puddle that
    surface tension holds together: its top below 3/4 of the ball's height and above 1.5
    spacings (measured 2.4 spacings, 0.48 of the ball; without surface tension a film
    one particle thick, its top at -0.1 spacings)."""
    import h5py
    import numpy as np

    from sphpipe.phases import Phase
    from sphpipe.scene import load_scene
    from sphpipe.scene.docs import HEAT_EXAMPLE
    from sphpipe.sim.run import simulate

    text = HEAT_EXAMPLE.read_text(encoding="utf-8")
    assert text.rstrip("\n") in PAGE.read_text(encoding="utf-8")
    out = tmp_path / "wax.h5"
    r = simulate(load_scene(HEAT_EXAMPLE, scale=0.5), out)
    assert r.error is None
    both = 0
    with h5py.File(out, "r") as f:
        names = sorted(f["frames"])
        for k, name in enumerate(names):
            ph, z = f["frames"][name]["phase"][()], f["frames"][name]["position"][()][:, 2]
            liquid, rigid = ph == Phase.LIQUID, ph == Phase.RIGID
            if k == 0:
                assert rigid.all()
            if liquid.any() and rigid.any():
                both += 1
                assert z[liquid].mean() < z[rigid].mean(), name
        assert both >= 10  # it melts over a third of a second or more, not at once
        assert np.all(ph == Phase.LIQUID) and 1.5 * 0.008 < z.max() < 0.75 * 0.04
