"""Scene files: the TOML schema, loading with overrides, and shape sampling."""

from .schema import Scene
from .load import SceneError, load_scene, LoadedScene

__all__ = ["Scene", "SceneError", "load_scene", "LoadedScene"]
