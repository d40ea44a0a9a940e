"""io/atomic.py: a file appears under its final name whole, or the previous one stays."""

import os

import pytest

from sphpipe.io.atomic import atomic_path, partial_path, write_text


def test_a_clean_block_leaves_only_the_final_file_with_the_new_content(tmp_path):
    path = tmp_path / "out.json"
    path.write_text("old")
    with atomic_path(path) as tmp:
        assert str(tmp) != str(path) and os.path.dirname(tmp) == str(tmp_path)
        with open(tmp, "w") as fh:
            fh.write("new")
        assert path.read_text() == "old", "the final name changes only when the block ends"
    assert path.read_text() == "new"
    assert sorted(os.listdir(tmp_path)) == ["out.json"]


def test_the_extension_is_kept_on_the_temporary_name(tmp_path):
    path = tmp_path / "frame_000000.png"
    with atomic_path(path, ext="png") as tmp:
        assert tmp.endswith(".png") and ".partial" in tmp
        open(tmp, "wb").close()
    assert partial_path("a.ply", ".ply") == "a.ply.partial.ply"
    assert partial_path("a.json") == "a.json.partial"
    assert sorted(os.listdir(tmp_path)) == ["frame_000000.png"]


def test_an_error_in_the_block_keeps_the_previous_file_and_removes_the_temporary(tmp_path):
    path = tmp_path / "mesh.ply"
    path.write_text("previous")
    with pytest.raises(RuntimeError, match="writer died"), \
            atomic_path(path, ext="ply", fsync=True) as tmp:
        with open(tmp, "w") as fh:
            fh.write("half a fi")
        raise RuntimeError("writer died")
    assert path.read_text() == "previous"
    assert sorted(os.listdir(tmp_path)) == ["mesh.ply"]


def test_an_error_before_anything_was_written_leaves_no_file(tmp_path):
    path = tmp_path / "new.json"
    with pytest.raises(KeyError), atomic_path(path):
        raise KeyError("nothing written")
    assert os.listdir(tmp_path) == []


def test_write_text_skips_identical_text_and_keeps_the_files_time(tmp_path):
    path = tmp_path / "render.json"
    assert write_text(path, "{}\n") is True
    old = 1_000_000_000_000_000_000  # 2001, far from now: any rewrite would change it
    os.utime(path, ns=(old, old))
    assert write_text(path, "{}\n") is False
    assert os.stat(path).st_mtime_ns == old
    assert write_text(path, "{}\n", skip_unchanged=False) is True
    assert os.stat(path).st_mtime_ns != old
    assert write_text(path, '{"a": 1}\n') is True
    assert path.read_text() == '{"a": 1}\n'
    assert sorted(os.listdir(tmp_path)) == ["render.json"]
