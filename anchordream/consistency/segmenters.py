"""The segmenter as the core uses it: a ``segmenter`` plugin component (see
``anchordream_register_segmenters`` in :mod:`anchordream.hookspecs`) and the folder it trains.

A trained segmenter's folder holds ``segmenter.json``, written last by its ``train`` and
changed whenever its weights are: the core knows a folder is trained by it, and keys the
scores by its contents (and the plugin's version), so that a retrained segmenter scores
every video again.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..fingerprints import ContentHashes, digest
from ..plugins import get_manager

#: what a trained segmenter's folder holds, written last (the plugin's record of it)
MARKER = "segmenter.json"


def is_trained(folder: str | Path) -> bool:
    return (Path(folder) / MARKER).is_file()


def segmenter_key(run, hashes: ContentHashes) -> str:
    """The key of the run's trained segmenter: its record and the plugin's version."""
    return digest(hashes.of(run.manifest.consistency.segmenter / MARKER), run.versions("segmenter"))


def build_segmenter(name: str, params: dict[str, Any]) -> Any:
    """The ``segmenter`` component ``name`` with its parameters (``consistency.params``)."""
    return get_manager().create("segmenter", name, **params)
