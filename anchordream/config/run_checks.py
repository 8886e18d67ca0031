"""Run checks: what a backbone will refuse, found before any work starts.

A render size the model cannot take used to surface after expansion, rendering and loading
the model (minutes at 2B). A backbone that can tell from its configuration files says so
through its parameter model, the light object that ``validate`` already builds (no hook, no
heavy import). The contract, for the ``params`` model a backbone registers:

    def check_run(self, frame_shape: tuple[int, int], window: int,
                  render: Mapping[str, Any] | None = None) -> list[str]

returns the problems the backbone will meet generating frames of ``frame_shape`` (height,
width of the tiled frame: every camera's view, tiled by ``backbone.generation.tile_mode``)
in windows of ``window`` frames from renders made with the renderer parameters ``render``
(the manifest's ``render.params``; None where no manifest says how the render was made),
one line each, empty when it will run. It reads
configuration files only: no weights, no torch. A model without ``check_run`` is not asked.

A ``consistency.segmenter`` that holds no trained segmenter is found here too, before the
render stage runs.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from pydantic import ValidationError

from ..errors import ManifestError, ManifestErrors
from .schema import Manifest
from .yaml_lines import line_for


def backbone_problems(component, params: Mapping[str, Any], frame_shape: tuple[int, int],
                      window: int, render: Mapping[str, Any] | None = None) -> list[str]:
    """The problems the backbone ``component`` reports for this run (see the module docstring).

    Parameters that fail the backbone's own model are not this check's to report: building
    the backbone (or ``validate``) names them.
    """
    if not _checks_runs(component):
        return []
    try:
        validated = component.params_model().model_validate(dict(params))
    except ValidationError:
        return []
    return list(validated.check_run(tuple(frame_shape), window, render))


def run_errors(manifest: Manifest, frame_shape: Callable[[], tuple[int, int]],
               manager=None) -> list[ManifestError]:
    """The errors :func:`check_run` raises, each on the line of the ``backbone`` section."""
    from ..plugins import get_manager

    component = (manager or get_manager()).get("backbone", manifest.backbone.name)
    if not _checks_runs(component):
        return []
    file, lines = str(manifest.source or "<manifest>"), manifest._lines
    return [ManifestError(file, "backbone", f"backbone {manifest.backbone.name!r}: {problem}",
                          line_for(lines, ("backbone",)))
            for problem in backbone_problems(component, manifest.backbone_params(), frame_shape(),
                                             manifest.backbone.generation.window, dict(manifest.render.params))]


def _checks_runs(component) -> bool:
    return hasattr(component.params_model(), "check_run")


def segmenter_errors(manifest: Manifest) -> list[ManifestError]:
    """``consistency.segmenter`` set to a folder that holds no trained segmenter (what the
    generate stage would find only after rendering): an error on that field's line."""
    from ..consistency.segmenters import is_trained

    folder = manifest.consistency.segmenter
    if folder is None or is_trained(folder):
        return []
    return [ManifestError(str(manifest.source or "<manifest>"), "consistency.segmenter",
                          f"{folder} holds no trained robot segmenter; train it with `anchordream consistency train "
                          f"{manifest.source or 'MANIFEST'}` (or remove consistency.segmenter: no scores then)",
                          line_for(manifest._lines, ("consistency", "segmenter")))]


def check_run(manifest: Manifest, frame_shape: Callable[[], tuple[int, int]], manager=None) -> None:
    """Raise every problem the manifest's backbone foresees for this run, one line each.

    ``frame_shape`` gives the (height, width) of the tiled frame; it is called only when the
    backbone has run checks, because it builds the cameras (and with them the embodiment,
    whose default cameras a bare camera name picks). Call it after :func:`validate_manifest`.
    """
    ManifestErrors.raise_if_any(run_errors(manifest, frame_shape, manager) + segmenter_errors(manifest))
