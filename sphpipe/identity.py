"""The identity of a run, in one place: what makes two simulations the same run.

A frame file (io/frames.py) and a checkpoint (sim/checkpoint.py) store it in their root
attributes; the pipeline (and through it the batch) skips a simulation whose complete
frame file carries the key of the scene it is asked to run, and goes on from a checkpoint
that carries it.
"""

from . import __version__

# the root attributes that hold the key, in frame files and checkpoints alike
RUN_KEY_ATTRS = ("scene", "scale", "overrides", "sphpipe_version")


def run_key(loaded):
    """The key of the run of ``loaded`` (scene.load.LoadedScene), as a dict of its root
    attributes: ``scene`` (the scene file's full text), ``scale`` (float), ``overrides``
    (the ``key.path=value`` strings joined by newlines), ``sphpipe_version``."""
    return {"scene": loaded.text, "scale": float(loaded.scale),
            "overrides": "\n".join(loaded.overrides), "sphpipe_version": __version__}


def same_scene(stored, key):
    """Whether two run keys (stored_run_key, run_key) name the same scene, scale and
    overrides, whatever sphpipe version wrote them: a checkpoint resumes across versions
    that keep its names (sim/checkpoint.py)."""
    return stored is not None and all(stored[k] == key[k] for k in ("scene", "scale",
                                                                      "overrides"))


def stored_run_key(attrs):
    """The run key stored in ``attrs`` (the root attributes of a frame file or checkpoint,
    any mapping), in run_key's form, or None when one of them is missing or unreadable:
    compare it with ``run_key(loaded)``."""
    try:
        return {"scene": str(attrs["scene"]), "scale": float(attrs["scale"]),
                "overrides": str(attrs["overrides"]),
                "sphpipe_version": str(attrs["sphpipe_version"])}
    except (KeyError, TypeError, ValueError):
        return None
