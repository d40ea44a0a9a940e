"""Damaged inputs (issue 33, after issue 18's in test_damaged_files.py): a truncated or
garbage mesh given to `render`, a damaged mesh sidecar, render manifest, sweep file,
batch index or journal, a truncated checkpoint or one of another format version, and
positions that are not finite in a frame. What the user reads of each is one line naming
the file and what is wrong, with a non-zero exit and no traceback, and nothing half
written under a final name; a record that the command itself rebuilds from its outputs
(render.json, the batch index and journal, a mesh's sidecar to `reconstruct`) is
rebuilt instead, the run's outputs whole.

The frames are tests/tiny_scene.py's scene (27 water particles) for 0.03 s: 4 frames;
the commands run in this process (cli_helpers.cli_here) except the sweep, which runs its
own Dask cluster in a child process.
"""

import json
import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from cli_helpers import cli_here
from tiny_scene import TINY

N_FRAMES = 4


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A folder with tiny.toml, tiny.h5 (4 frames), meshes/ (its VTUs) and meshes_ply/,
    and stopped.h5 with stopped.h5.ckpt (a run stopped at step 15, frames 0..1)."""
    from sphpipe.scene import load_scene
    from sphpipe.sim.run import simulate
    from sphpipe.surface.run import reconstruct_file

    d = tmp_path_factory.mktemp("damaged_inputs")
    (d / "tiny.toml").write_text(TINY.replace("duration = 0.01", "duration = 0.03"),
                                 encoding="utf-8")
    loaded = load_scene(d / "tiny.toml")
    assert simulate(loaded, d / "tiny.h5").frames == N_FRAMES
    for out, fmt in (("meshes", "vtu"), ("meshes_ply", "ply")):
        assert reconstruct_file(d / "tiny.h5", d / out, fmt=fmt)["written"] == N_FRAMES
    steps = iter(range(1, 10**6))
    r = simulate(loaded, d / "stopped.h5", stop=lambda: 15 if next(steps) == 15 else None)
    assert r.interrupted == 15 and r.frames == 2 and (d / "stopped.h5.ckpt").exists()
    return d


def _one_line(r, code, *words):
    """The command failed with ``code`` and one stderr line holding every word."""
    assert "Traceback" not in r.stderr + r.stdout, r.stderr
    assert r.returncode == code, (r.returncode, r.stderr, r.stdout)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def _pngs(folder):
    return sorted(n for n in os.listdir(folder) if n.endswith(".png")) \
        if os.path.isdir(folder) else []


def _damage(path, how):
    data = path.read_bytes()
    path.write_bytes({"truncated": data[: len(data) // 2], "garbage": b"\x00\xffgarbage" * 50,
                      "empty": b""}[how])


# ----------------------------------------------------------------------------- meshes

@pytest.mark.parametrize("how", ["truncated", "garbage", "empty"])
@pytest.mark.parametrize("fmt", ["vtu", "ply"])
def test_a_damaged_mesh_is_named_in_one_line_and_nothing_is_drawn(run, tmp_path, capsys,
                                                                  monkeypatch, fmt, how):
    """A VTU that meshio cannot read made meshio print its own message and call
    sys.exit(1) (exit 1, "Error: Couldn't read file ... as vtu", no file of ours named
    in our words); so did an empty PLY."""
    src = run / ("meshes" if fmt == "vtu" else "meshes_ply")
    shutil.copytree(src, tmp_path / "m")
    bad = tmp_path / "m" / f"frame_000002.{fmt}"
    _damage(bad, how)
    r = cli_here(["render", "m", "-o", "png", "--resolution", "64x48", "--no-progress"],
                 capsys, monkeypatch, tmp_path)
    _one_line(r, 2, f"m/frame_000002.{fmt}: cannot read mesh",
              f"damaged or not a {fmt.upper()} file")
    assert r.stdout == "" and _pngs(tmp_path / "png") == []


# ----------------------------------------------------------------------------- sidecars

SIDECARS = {"not JSON": "garbage{", "a JSON list": "[1, 2]", "empty": "",
            "a source that is no path": '{"source": 5, "frame": 2}'}


@pytest.mark.parametrize("content", list(SIDECARS.values()), ids=list(SIDECARS))
def test_a_damaged_sidecar_stops_render_and_reconstruct_writes_it_again(
        run, tmp_path, capsys, monkeypatch, content):
    """Render passed over a sidecar it could not read (exit 0), drawing that frame
    without what it names (the frame file: the scene's look when it is the first frame's,
    the particles under the liquid or on the cut otherwise), or failed with a TypeError
    traceback (a source that is no path); reconstruct failed with an AttributeError
    traceback on a sidecar of a JSON list."""
    shutil.copy(run / "tiny.h5", tmp_path / "tiny.h5")
    shutil.copytree(run / "meshes", tmp_path / "m")
    side = tmp_path / "m" / "frame_000002.vtu.json"
    side.write_text(content)
    render = ["render", "m", "-o", "png", "--resolution", "64x48", "--no-progress"]
    r = cli_here(render, capsys, monkeypatch, tmp_path)
    _one_line(r, 2, "m/frame_000002.vtu.json: damaged mesh sidecar",
              "`sphpipe reconstruct` writes it again")
    assert _pngs(tmp_path / "png") == []
    r = cli_here(["reconstruct", "tiny.h5", "-o", "m", "--no-progress"], capsys, monkeypatch,
                 tmp_path)
    assert (r.returncode, r.stderr) == (0, ""), r.stderr
    assert r.stdout.startswith(f"wrote 1 meshes, skipped {N_FRAMES - 1} up to date")
    doc = json.loads(side.read_text())
    assert doc["source"] == "../tiny.h5" and doc["frame"] == 2
    r = cli_here(render, capsys, monkeypatch, tmp_path)
    assert (r.returncode, r.stderr) == (0, ""), r.stderr
    assert _pngs(tmp_path / "png") == [f"frame_{k:06d}.png" for k in range(N_FRAMES)]


# ----------------------------------------------------------------------------- render.json

@pytest.mark.parametrize("content", ["garbage{", "[1]", '{"frames": [1]}', ""],
                         ids=["not JSON", "a list", "frames a list", "empty"])
def test_a_damaged_render_manifest_is_rebuilt_from_the_images(run, tmp_path, capsys,
                                                              monkeypatch, content):
    """render.json only records what the images were drawn from; each PNG says so itself
    (its stamp), so a damaged manifest is rebuilt without drawing an image again. A JSON
    list or a list of frames was an AttributeError traceback."""
    render = ["render", str(run / "meshes"), "-o", "png", "--resolution", "64x48",
              "--no-progress"]
    assert cli_here(render, capsys, monkeypatch, tmp_path).returncode == 0
    made = {n: os.stat(tmp_path / "png" / n).st_mtime_ns for n in _pngs(tmp_path / "png")}
    assert len(made) == N_FRAMES
    (tmp_path / "png" / "render.json").write_text(content)
    r = cli_here(render + ["--movie"], capsys, monkeypatch, tmp_path)
    assert (r.returncode, r.stderr) == (0, ""), r.stderr
    assert r.stdout.startswith(f"rendered 0 images, skipped {N_FRAMES} up to date")
    assert {n: os.stat(tmp_path / "png" / n).st_mtime_ns for n in made} == made
    doc = json.loads((tmp_path / "png" / "render.json").read_text())
    assert sorted(doc["frames"]) == sorted(made) and doc["movie"]


# ----------------------------------------------------------------------------- checkpoints

def _checkpoint_cases(size):
    """{case: (the bytes' damage, or the format_version written; what the line says)}"""
    return {"truncated": ("truncated", f"truncated: {size // 2:,} of its {size:,} bytes"),
            "zero bytes": ("empty", "not an HDF5 file"),
            "garbage": ("garbage", "not an HDF5 file"),
            "format_version 1": (1, "format_version 1 (a pickle of the solver"),
            "format_version 0": (0, "format_version 0, this sphpipe reads 2"),
            "format_version text": ("2.0x", "format_version 2.0x, this sphpipe reads 2")}


@pytest.mark.parametrize("case", list(_checkpoint_cases(0)))
def test_a_damaged_or_older_checkpoint_is_named_in_one_line_and_nothing_is_written(
        run, tmp_path, capsys, monkeypatch, case):
    """A truncated checkpoint was "unreadable checkpoint (Unable to synchronously open
    file)"; a format_version that is no number a ValueError traceback."""
    for name in ("tiny.toml", "stopped.h5", "stopped.h5.ckpt"):
        shutil.copy(run / name, tmp_path / name)
    ckpt = tmp_path / "stopped.h5.ckpt"
    how, words = _checkpoint_cases(ckpt.stat().st_size)[case]
    if case.startswith("format_version"):
        with h5py.File(ckpt, "r+") as f:
            f.attrs["format_version"] = how
    else:
        _damage(ckpt, how)
    frames = (tmp_path / "stopped.h5").read_bytes()
    r = cli_here(["simulate", "--resume", "stopped.h5", "--no-progress"], capsys,
                 monkeypatch, tmp_path)
    _one_line(r, 2, "stopped.h5.ckpt: ", words, "simulate again without --resume")
    assert (tmp_path / "stopped.h5").read_bytes() == frames  # not reopened, nothing added
    assert sorted(os.listdir(tmp_path)) == ["stopped.h5", "stopped.h5.ckpt", "tiny.toml"]


# ----------------------------------------------------------------------------- NaN positions

BAD = "frame 2: 4 of 27 particles have a position that is not finite (NaN or inf)"


@pytest.fixture
def nan_frames(run, tmp_path):
    """tiny.h5 with three NaN coordinates and one inf in frame 2 (four particles)."""
    path = tmp_path / "nan.h5"
    shutil.copy(run / "tiny.h5", path)
    with h5py.File(path, "r+") as f:
        x = f["frames/000002/position"]
        a = x[()]
        assert len(a) == 27
        a[[3, 7, 8], 1] = np.nan
        a[5, 0] = np.inf
        x[...] = a
    return path


@pytest.mark.parametrize("cmd, made", [
    (["reconstruct", "nan.h5", "-o", "out"], "frame_{k:06d}.vtu"),
    (["export", "nan.h5", "-o", "out"], "particles_{k:06d}.vtk"),
    (["render", "nan.h5", "--particles", "-o", "out", "--resolution", "64x48"],
     "frame_{k:06d}.png"),
], ids=["reconstruct", "export", "render"])
def test_a_frame_with_positions_that_are_not_finite_is_named_and_skipped(
        nan_frames, tmp_path, capsys, monkeypatch, cmd, made):
    """It was reconstructed into a mesh of what the finite particles gave (exit 0, numpy's
    RuntimeWarnings), exported with its NaN (exit 0), or a ValueError traceback in the
    render's floor."""
    r = cli_here(cmd + ["--no-progress"], capsys, monkeypatch, tmp_path)
    _one_line(r, 1, f"nan.h5: {BAD}; skipped")
    files = sorted(n for n in os.listdir(tmp_path / "out") if n.endswith(made[-4:]))
    assert files == [made.format(k=k) for k in range(N_FRAMES) if k != 2]


def test_info_refuses_a_last_frame_with_positions_that_are_not_finite(
        nan_frames, tmp_path, capsys, monkeypatch):
    """info reads the first and the last frame: their bounds were NaN, and --json wrote
    NaN, which is no JSON."""
    with h5py.File(nan_frames, "r+") as f:
        del f["frames/000003"]  # frame 2 is the last
    for extra in ([], ["--json"]):
        r = cli_here(["info", "nan.h5", *extra], capsys, monkeypatch, tmp_path)
        _one_line(r, 2, f"nan.h5: damaged frame file: {BAD}")
        assert r.stdout == ""


# ----------------------------------------------------------------------------- sweeps

SWEEP = ('scene = "s.toml"\nset = ["simulation.duration=0.02"]\n\n[grid]\n'
         'materials.water.gas_constant = [100.0]\n')


@pytest.mark.parametrize("content, words", [
    (SWEEP[:30], "not valid TOML: Unterminated string"),
    (SWEEP[:75], "not valid TOML"),
    ('x = [1, 2\n[grid', "not valid TOML: Unclosed array (at line 2"),
    (b"\x98\xff\x00", "not valid TOML: 'utf-8' codec can't decode"),
    ("", "scene: expected the scene file's path"),
    ('scene = "s.toml"\n[grid]\n', "grid: expected a table"),
    (None, "cannot read sweep file (No such file or directory)"),
], ids=["cut in a string", "cut in [grid]", "not TOML", "not text", "empty",
        "cut after [grid]", "missing"])
def test_a_damaged_sweep_file_is_named_in_one_line(tmp_path, capsys, monkeypatch, content,
                                                   words):
    """Each was "a sweep needs at least one --grid key.path=v1,v2,..." (the file taken for
    a scene, its fault not named)."""
    (tmp_path / "s.toml").write_text(TINY)
    if isinstance(content, bytes):
        (tmp_path / "sw.toml").write_bytes(content)
    elif content is not None:
        (tmp_path / "sw.toml").write_text(content)
    r = cli_here(["sweep", "sw.toml", "-o", "out", "--no-progress"], capsys, monkeypatch,
                 tmp_path)
    _one_line(r, 2, "sw.toml: ", words)
    assert not (tmp_path / "out").exists()


def test_a_damaged_batch_index_journal_and_manifest_do_not_fail_the_sweep(tmp_path):
    """A sweep again over a damaged sweep.json (its index), a batch.log with a line cut
    short and one of garbage, and a damaged render.json (so that its render tasks find
    their images made, and read the journal to name them once): it was "render task
    failed: JSONDecodeError" for every image (exit 3). Now the point is done, the index
    whole, and the journal names every image once."""
    (tmp_path / "s.toml").write_text(TINY)
    (tmp_path / "sw.toml").write_text(SWEEP)
    cmd = [sys.executable, "-m", "sphpipe.cli", "sweep", "sw.toml", "-o", "out",
           "--no-progress", "--workers", "1", "--threads", "1", "--resolution", "64x48"]

    def sweep():
        return subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)

    r = sweep()
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out"
    point = out / "gas_constant=100"
    (out / "sweep.json").write_text('{"sweep": {"scene": "s.t')
    with open(out / "batch.log", "ab") as fh:
        fh.write(b'{"output": "gas_constant=100/png/frame_0000\n\x00\xff[1, 2]\n')
    (point / "png" / "render.json").write_text("garbage{")
    r = sweep()
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert "gas_constant=100                 done" in r.stdout, r.stdout
    rec = json.loads((out / "sweep.json").read_text())["points"][0]
    assert rec["status"] == "done" and rec["outcome"]["frames"] == 3
    from sphpipe.batch import read_journal

    named = [rec["output"] for rec in read_journal(str(out / "batch.log"))]
    pngs = [f"gas_constant=100/png/{n}" for n in _pngs(point / "png")]
    assert len(pngs) == 3 and all(named.count(p) == 1 for p in pngs), named
    assert json.loads((point / "png" / "render.json").read_text())["frames"]
