"""Damaged inputs and outputs that cannot be written (issue 18): a truncated, a newer-format
or a damaged frame file, a full disk and a path that cannot be a folder each give one
line and a non-zero exit, never a traceback; a damaged frame is named and skipped while
the good ones are still written.

The frame file is tests/tiny_scene.py's scene (a 0.15 m box of water at 5 cm spacing)
run for 0.1 s: 11 frames; every command runs as ``python -m sphpipe.cli`` in a child
process.
"""

import os
import subprocess
import sys

import h5py
import pytest

from tiny_scene import TINY

N_FRAMES = 11


def _cli(args, cwd):
    return subprocess.run([sys.executable, "-m", "sphpipe.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300, env=dict(os.environ))


def _one_line(r, code, *words):
    """The command failed with ``code`` and one stderr line holding every word."""
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == code, (r.returncode, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    d = tmp_path_factory.mktemp("damaged")
    (d / "tiny.toml").write_text(TINY.replace("duration = 0.01", "duration = 0.1"),
                                 encoding="utf-8")
    r = _cli(["simulate", "tiny.toml", "-o", "tiny.h5", "--no-progress"], d)
    assert r.returncode == 0, r.stderr
    with h5py.File(d / "tiny.h5", "r") as f:
        assert len(f["frames"]) == N_FRAMES
    return d / "tiny.h5"


def test_truncated_file_is_named_truncated_not_locked(frames, tmp_path):
    """It was reported as "locked: another process is writing it" (h5py's message for a
    truncated file holds 'sblock')."""
    cut = tmp_path / "cut.h5"
    data = frames.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    for cmd in (["info", cut], ["reconstruct", cut, "-o", tmp_path / "m", "--no-progress"]):
        line = _one_line(_cli(cmd, tmp_path), 2, str(cut), "truncated",
                         f"{len(data) // 2:,} of its {len(data):,} bytes")
        assert "locked" not in line
    assert not (tmp_path / "m").exists()


def test_newer_format_version_is_refused_with_one_line(frames, tmp_path):
    new = tmp_path / "new.h5"
    new.write_bytes(frames.read_bytes())
    with h5py.File(new, "r+") as f:
        f.attrs["format_version"] = 99
    _one_line(_cli(["info", new], tmp_path), 2, "format_version 99", "newer", "upgrade")


def test_a_frame_missing_a_dataset_is_skipped_and_the_rest_written(frames, tmp_path):
    """It was a KeyError traceback that wrote none of the good frames."""
    bad = tmp_path / "bad.h5"
    bad.write_bytes(frames.read_bytes())
    with h5py.File(bad, "r+") as f:
        del f["frames/000004/position"]
    r = _cli(["reconstruct", bad, "-o", tmp_path / "m", "--no-progress"], tmp_path)
    _one_line(r, 1, "frame 4: no dataset position; skipped")
    assert r.stdout.startswith(f"wrote {N_FRAMES - 1} meshes"), r.stdout
    meshes = sorted(n for n in os.listdir(tmp_path / "m") if n.endswith(".vtu"))
    assert meshes == [f"frame_{k:06d}.vtu" for k in range(N_FRAMES) if k != 4]
    r = _cli(["render", bad, "--particles", "-o", tmp_path / "p", "--no-progress",
              "--resolution", "64x48"], tmp_path)
    _one_line(r, 1, "frame 4: no dataset position; skipped")
    pngs = sorted(n for n in os.listdir(tmp_path / "p") if n.endswith(".png"))
    assert len(pngs) == N_FRAMES - 1 and "frame_000004.png" not in pngs


def test_outputs_that_cannot_be_written_are_one_line(frames, tmp_path):
    """A folder where a file is, and a full disk (/dev/full: every write fails ENOSPC)."""
    (tmp_path / "afile").write_text("x")
    _one_line(_cli(["reconstruct", frames, "-o", tmp_path / "afile" / "m", "--no-progress"],
                   tmp_path), 1, "Not a directory")
    if os.path.exists("/dev/full"):
        (tmp_path / "tiny.toml").write_text(TINY, encoding="utf-8")
        _one_line(_cli(["simulate", "tiny.toml", "-o", "/dev/full", "--no-progress"], tmp_path),
                  2, "/dev/full: cannot create the frame file", "No space left on device")


def test_disk_full_while_writing_keeps_the_finished_frames(tmp_path, monkeypatch):
    """A write that fails mid-run (ENOSPC at frame 3): one line naming the file and the
    frame; the frame file keeps frames 0..2 and stays readable."""
    from sphpipe.io import frames as fr
    from sphpipe.scene import load_scene
    from sphpipe.sim.run import simulate

    (tmp_path / "tiny.toml").write_text(TINY.replace("duration = 0.01", "duration = 0.1"),
                                        encoding="utf-8")
    real = fr.FrameWriter.write

    def write(self, *a, **k):
        if self.count == 3:
            raise OSError(28, "No space left on device")
        return real(self, *a, **k)

    monkeypatch.setattr(fr.FrameWriter, "write", write)
    out = tmp_path / "full.h5"
    with pytest.raises(fr.FormatError) as e:
        simulate(load_scene(tmp_path / "tiny.toml"), out)
    assert str(e.value) == (f"{out}: cannot write frame 3 (No space left on device); "
                            "frames 0..2 are kept")
    with h5py.File(out, "r") as f:
        assert sorted(f["frames"]) == ["000000", "000001", "000002"]
        assert bool(f.attrs["complete"]) is False
