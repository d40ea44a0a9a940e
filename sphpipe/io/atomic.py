"""One atomic writer: a file appears under its final name whole, or not at all.

Every output of the pipeline (frame indexes, meshes and their sidecars, images, movies,
checkpoints, batch indexes) is written under a temporary name beside its final one and
renamed over it once complete, so a kill at any moment leaves the previous file or the
new one, never a half-written file under the final name.
"""

import contextlib
import os


def partial_path(path, ext=None):
    """The temporary name beside ``path`` (``PATH.partial`` or ``PATH.partial.EXT``, the
    extension kept for writers that choose their format from it)."""
    return f"{path}.partial" if not ext else f"{path}.partial.{ext.lstrip('.')}"


@contextlib.contextmanager
def atomic_path(path, ext=None, fsync=False):
    """Yield a temporary path beside ``path``; when the block ends without an exception
    the file written there is (optionally fsync'ed and) renamed over ``path``, otherwise
    it is removed. ``ext``: an extension kept on the temporary name."""
    tmp = partial_path(path, ext)
    try:
        yield tmp
        if fsync:
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def write_text(path, text, skip_unchanged=True):
    """Write ``text`` to ``path`` atomically. With ``skip_unchanged`` an existing file of
    the same text is not touched (an up-to-date run changes no file's time). Returns
    whether the file was written."""
    if skip_unchanged:
        try:
            with open(path) as fh:
                if fh.read() == text:
                    return False
        except (OSError, UnicodeDecodeError):
            pass
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        fh.write(text)
    return True
