"""AnchorDream: embodiment-aware robot data synthesis.

Importing this package is light: torch, mujoco, pybullet and diffusers are imported by the
plugins that need them, when a component is first built.
"""

from __future__ import annotations

from typing import Any

from . import embodiment as _embodiment_module  # noqa: F401  (first, so the function below wins the name)
from . import renderer as _renderer_module  # noqa: F401  (likewise for anchordream.renderer)
from . import backbone as _backbone_module  # noqa: F401  (likewise for anchordream.backbone)
from .errors import AnchorDreamError, ManifestError, PluginError
from .hookspecs import hookimpl
from .manifest import Manifest, load_manifest
from .plugins import get_manager

__version__ = "0.1.0"

__all__ = [
    "AnchorDreamError", "ManifestError", "PluginError", "Manifest", "hookimpl",
    "load_manifest", "get_manager", "embodiment", "renderer", "operator", "backbone",
    "dataset_reader", "dataset_writer", "executor", "__version__",
]


def embodiment(name: str, **params: Any) -> Any:
    """Build a registered embodiment, e.g. ``anchordream.embodiment("piper")``."""
    return get_manager().create("embodiment", name, **params)


def renderer(name: str, *args: Any, **params: Any) -> Any:
    """Build a registered renderer, e.g. ``anchordream.renderer("mujoco", robot)``."""
    return get_manager().create("renderer", name, *args, **params)


def operator(name: str, **params: Any) -> Any:
    """Build a registered trajectory operator with its parameters."""
    return get_manager().create("operator", name, **params)


def backbone(name: str, *args: Any, **params: Any) -> Any:
    """Build a registered video backbone, e.g. ``anchordream.backbone("cosmos", model=...)``."""
    return get_manager().create("backbone", name, *args, **params)


def dataset_reader(name: str, **params: Any) -> Any:
    return get_manager().create("dataset_reader", name, **params)


def dataset_writer(name: str, **params: Any) -> Any:
    return get_manager().create("dataset_writer", name, **params)


def executor(name: str, **params: Any) -> Any:
    return get_manager().create("executor", name, **params)
