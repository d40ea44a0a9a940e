"""A new user's mistakes, in plain words (issue 16): the exact one-line texts.

Each case runs the console entry point (``sphpipe.cli:run``) in this process and
compares the whole stderr line. Before: "Extra inputs are not permitted (got 20)" with no
suggestion; "Field required [and 1 more error]" hiding the unknown key next to it;
"Input tag 'ball' found using 'shape' does not match any of the expected tags";
`--frames 100:200` on a short file called the syntax wrong; `--color-by auto` was
refused on the command line; `sphpipe` alone squashed its usage onto one line.
"""

import os
import subprocess
import sys

import pytest

from cli_helpers import cli_here
from tiny_scene import TINY


def _cli(args, capsys, monkeypatch, cwd):
    r = cli_here(args, capsys, monkeypatch, cwd)
    return r.returncode, r.stdout, r.stderr


SCENE_CASES = {
    "misspelt-table": (
        lambda t: t.replace("[simulation]", "[simulaton]"),
        "simulaton: unknown key `simulaton` (did you mean `simulation`?); 1 more: "
        "simulation: required key missing"),
    "misspelt-required-key": (
        lambda t: t.replace("particle_spacing", "particle_spacng"),
        "simulation.particle_spacng: unknown key `particle_spacng` (did you mean "
        "`particle_spacing`?); 1 more: simulation.particle_spacing: required key missing"),
    "unknown-shape": (
        lambda t: t.replace('shape = "box"', 'shape = "ball"'),
        "objects[0].shape: unknown shape 'ball' (expected one of box, sphere, cylinder, mesh)"),
    "unknown-phase": (
        lambda t: t.replace("gas_constant = 100.0", 'gas_constant = 100.0\nphase = "gas"'),
        "materials.water.phase: expected 'liquid', 'elastic' or 'rigid' (got 'gas')"),
    "key-of-another-shape": (
        lambda t: t + "radius = 1.0\n",
        "objects[0].radius: unknown key `radius` (expected one of: angular_velocity, "
        "bonded_to, clamp, fixed, material, max, min, name, path, release_time, shape, "
        "temperature, velocity)"),
}


@pytest.mark.parametrize("case", list(SCENE_CASES))
def test_scene_mistakes_read_in_plain_words(case, tmp_path, capsys, monkeypatch):
    edit, want = SCENE_CASES[case]
    (tmp_path / "s.toml").write_text(edit(TINY), encoding="utf-8")
    code, out, err = _cli(["simulate", "s.toml", "-o", "o.h5", "--no-progress"], capsys,
                          monkeypatch, tmp_path)
    assert code == 2 and out == ""
    assert err == f"error: s.toml: {want}\n"


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    d = tmp_path_factory.mktemp("messages")
    (d / "tiny.toml").write_text(TINY, encoding="utf-8")
    r = subprocess.run([sys.executable, "-m", "sphpipe.cli", "simulate", "tiny.toml", "-o",
                        "tiny.h5", "--no-progress"], cwd=d, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    return d / "tiny.h5"  # 2 frames: duration 0.01 s at 100 fps


def test_an_empty_frame_range_names_the_file_frame_count(frames, capsys, monkeypatch):
    code, out, err = _cli(["reconstruct", frames, "-o", "m", "--frames", "100:200",
                           "--no-progress"], capsys, monkeypatch, frames.parent)
    assert code == 2
    assert err == ("error: --frames 100:200: selects no frame (the file has 2 frames, "
                   "0..1)\n")
    code, out, err = _cli(["reconstruct", frames, "-o", "m", "--frames", "1:x",
                           "--no-progress"], capsys, monkeypatch, frames.parent)
    assert err == "error: --frames 1:x: expected START:STOP:STEP or a frame number\n"


def test_color_by_auto_is_accepted_on_the_command_line(frames, capsys, monkeypatch):
    pytest.importorskip("pyvista")
    code, out, err = _cli(["render", frames, "--particles", "-o", "png", "--color-by", "auto",
                           "--resolution", "64x48", "--no-progress"], capsys, monkeypatch,
                          frames.parent)
    assert code == 0, err
    assert out.startswith("rendered 2 images")


def test_sphpipe_alone_prints_its_usage_on_lines_and_exits_2(capsys, monkeypatch, tmp_path):
    code, out, err = _cli([], capsys, monkeypatch, tmp_path)
    assert code == 2 and out == ""
    lines = err.splitlines()
    assert lines[0] == "Usage: sphpipe [OPTIONS] COMMAND [ARGS]..."
    commands = {ln.split()[0] for ln in lines[lines.index("Commands:") + 1:] if ln.startswith("  ")
                and not ln.startswith("    ")}
    assert commands == {"batch", "export", "info", "reconstruct", "render", "run", "simulate",
                        "sweep"}
    assert "..." not in "\n".join(lines[lines.index("Commands:"):]), "descriptions cut off"


# what run does not take from the stage commands, and why: it renders meshes, always
# writes the movie, has its own -o folder, and reconstructs its own frame file (whose
# spacing and up axis it knows: --spacing and --up are for other tools' particle files)
NOT_FOR_RUN = {"--particles", "--movie", "-o", "--output", "--spacing", "--up"}


def test_run_takes_every_option_of_reconstruct_and_render():
    from sphpipe.cli import main

    def options(name):
        return {o for p in main.commands[name].params for o in (*p.opts, *p.secondary_opts)
                if o.startswith("-")}

    missing = (options("reconstruct") | options("render")) - options("run") - NOT_FOR_RUN
    assert missing == set()


def test_sweep_and_batch_take_every_option_of_run():
    """What run passes to its stages, a sweep or batch passes to every run (--workers
    there counts Dask workers: the frames are spread over them)."""
    from sphpipe.cli import main

    def options(name):
        return {o for p in main.commands[name].params for o in (*p.opts, *p.secondary_opts)
                if o.startswith("-")}

    for name in ("sweep", "batch"):
        assert options("run") - options(name) == set(), name


def test_run_passes_the_stage_options_on(tmp_path):
    """--format vtu, --smooth, --resolution and --color-by through run reach the meshes and
    the images (tests/golden_cases.py's scene, 5 frames)."""
    pytest.importorskip("pyvista")
    import imageio.v3 as iio

    import golden_cases as g

    (tmp_path / "warm_cold.toml").write_text(g.SCENE, encoding="utf-8")
    r = subprocess.run([sys.executable, "-m", "sphpipe.cli", "run", "warm_cold.toml", "-o", "out",
                        "--no-progress", "--format", "vtu", "--smooth", "2",
                        "--resolution", "160x120", "--color-by", "phase", "--no-shadows"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    meshes = sorted(p.name for p in (tmp_path / "out" / "meshes").glob("frame_*"))
    assert meshes and all(n.endswith((".vtu", ".vtu.json")) for n in meshes), meshes
    img = iio.imread(tmp_path / "out" / "png" / "frame_000000.png")
    assert img.shape[:2] == (120, 160)


def test_a_moved_run_folder_still_names_its_frame_file_and_the_series_skips_empty_meshes(
        tmp_path):
    """Sidecars name the frame file relative to the meshes, so a run folder moved as a
    whole finds its scene again (render's settings come from it). A part with no
    particle in a frame (here --by phase's solid part: the tiny scene is all liquid) keeps
    its empty mesh file, marked "vertices": 0 in its sidecar, and the series leaves it
    out, so ParaView never opens an empty mesh."""
    import json
    import shutil

    from sphpipe.render.images import source_of
    from sphpipe.scene import load_scene
    from sphpipe.sim.run import simulate
    from sphpipe.surface.run import reconstruct_file

    run = tmp_path / "run"
    run.mkdir()
    (run / "tiny.toml").write_text(TINY, encoding="utf-8")
    simulate(load_scene(run / "tiny.toml"), run / "tiny.h5")
    reconstruct_file(run / "tiny.h5", run / "meshes", by="phase")
    moved = tmp_path / "elsewhere"
    shutil.move(run, moved)
    mesh = moved / "meshes" / "frame_000000_liquid.vtu"
    assert os.path.samefile(source_of([str(mesh)]), moved / "tiny.h5")
    with open(moved / "meshes" / "frame_000000_solid.vtu.json") as fh:
        assert json.load(fh)["vertices"] == 0  # tiny is all liquid
    assert (moved / "meshes" / "frame_000000_solid.vtu").exists()
    with open(moved / "meshes" / "surface_solid.vtu.series") as fh:
        assert json.load(fh)["files"] == []
    with open(moved / "meshes" / "surface_liquid.vtu.series") as fh:
        assert len(json.load(fh)["files"]) == 2


@pytest.mark.parametrize("command", ["simulate", "info", "reconstruct", "render", "run",
                                     "export"])
def test_every_command_help_shows_an_example(command):
    """`sphpipe CMD --help` ends with an example of CMD on its own line."""
    from click.testing import CliRunner

    from sphpipe.cli import main

    r = CliRunner().invoke(main, [command, "--help"])
    assert r.exit_code == 0
    lines = r.output.splitlines()
    i = lines.index("  Example:")
    assert lines[i + 1].startswith(f"    sphpipe {command} "), lines[i + 1]
