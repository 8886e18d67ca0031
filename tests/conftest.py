"""Shared fixtures: a toy plugin registered on the process-wide manager (llm's way)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
from pydantic import BaseModel, ConfigDict, Field

from anchordream import hookimpl
from anchordream.plugins import get_manager


class ToyParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    size: int = Field(1, ge=1)


class ToyComponent:
    Params = ToyParams

    def __init__(self, *args, size: int = 1):
        self.args, self.size = args, size


class ToyPlugin:
    """Registers one component named 'toy' of every kind."""

    @hookimpl
    def anchordream_register_embodiments(self, register):
        register("toy", ToyComponent)

    @hookimpl
    def anchordream_register_renderers(self, register):
        register("toy", ToyComponent)

    @hookimpl
    def anchordream_register_backbones(self, register):
        register("toy", ToyComponent)

    @hookimpl
    def anchordream_register_dataset_readers(self, register):
        register("toy", ToyComponent)

    @hookimpl
    def anchordream_register_dataset_writers(self, register):
        register("toy", ToyComponent)


@pytest.fixture
def toy_plugins():
    manager = get_manager()
    manager.register(ToyPlugin(), name="toy", distribution="anchordream-toy")
    try:
        yield manager
    finally:
        manager.unregister("toy")


@pytest.fixture
def write_manifest(tmp_path: Path):
    """Write a manifest (with a seed folder next to it) and return its path."""
    (tmp_path / "seed").mkdir()

    def write(text: str, name: str = "manifest.yaml") -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text).lstrip())
        return path

    return write


TOY_MANIFEST = """
version: 1
name: toy-task
seed:
  reader: toy
  path: seed
embodiment:
  name: toy
render:
  renderer: toy
  params: {size: 2}
backbone:
  name: toy
output:
  writer: toy
expand:
  operators:
    - name: time_rescale
      params: {speed: 0.5}
"""
