"""Plugin checks: every plugin a manifest names is known and available and accepts its parameters.

Each plugin validates its own parameters with its own pydantic model; an embodiment given
as a descriptor file is the core's own, and :class:`anchordream.robot.EmbodimentParams`
validates its parameters. Every error is collected, so one pass reports them all.
"""

from __future__ import annotations

from collections.abc import Collection

from pydantic import BaseModel, ValidationError

from ..errors import ManifestError, ManifestErrors, PluginError
from .messages import field_errors, param_message
from .schema import (
    BackboneConfig,
    ConsistencyConfig,
    EmbodimentConfig,
    ExecutionConfig,
    Manifest,
    OutputConfig,
    RenderConfig,
    SeedConfig,
)
from .yaml_lines import dotted, line_for

#: (kind, plugin name, field path of its section, parameters); the name of an embodiment
#: descriptor is ``None``, and parameters that are not a mapping are ``None``
Ref = tuple[str, str | None, tuple, dict | None]

#: kind -> its section, the section's model and the field naming the plugin
_SECTIONS: dict[str, tuple[str, type[BaseModel], str]] = {
    "dataset_reader": ("seed", SeedConfig, "reader"),
    "embodiment": ("embodiment", EmbodimentConfig, "name"),
    "renderer": ("render", RenderConfig, "renderer"),
    "backbone": ("backbone", BackboneConfig, "name"),
    "dataset_writer": ("output", OutputConfig, "writer"),
    "executor": ("execution", ExecutionConfig, "executor"),
}
#: section fields handed to the plugin as parameters (see Manifest.backbone_params / executor_params)
_LIFTED = {"backbone": ("model", "lora"), "executor": ("workers",)}


def check_plugins(manifest: Manifest, manager=None, kinds: Collection[str] | None = None) -> None:
    """Every plugin name is known and available, and its parameters pass its own model
    (only the plugins of ``kinds`` when given)."""
    ManifestErrors.raise_if_any(plugin_errors(manifest, manager, kinds))


def plugin_errors(manifest: Manifest, manager=None, kinds: Collection[str] | None = None) -> list[ManifestError]:
    """The errors :func:`check_plugins` raises, in the order of their lines."""
    refs: list[Ref] = list(manifest.plugin_refs())
    if manifest.embodiment.descriptor is not None:
        refs.append(("embodiment", None, ("embodiment",), manifest.embodiment.params))
    return _errors(_of_kinds(refs, kinds), str(manifest.source or "<manifest>"), manifest._lines, manager)


def data_plugin_errors(data: dict, file: str, lines: dict, manager=None,
                       kinds: Collection[str] | None = None) -> list[ManifestError]:
    """The plugin errors of manifest data that failed the schema, as far as it can be read.

    Names and parameters of the wrong type are left out: the schema reported those.
    """
    return _errors(_of_kinds(_refs_in_data(data), kinds), file, lines, manager)


def _of_kinds(refs: list[Ref], kinds: Collection[str] | None) -> list[Ref]:
    return refs if kinds is None else [r for r in refs if r[0] in kinds]


def _refs_in_data(data: dict) -> list[Ref]:
    def section(key: str) -> dict:
        value = data.get(key)
        return value if isinstance(value, dict) else {}

    def params(kind: str, values: dict) -> dict | None:
        given = values.get("params", {})
        if not isinstance(given, dict):
            return None
        return {**{key: values[key] for key in _LIFTED.get(kind, ()) if values.get(key) is not None},
                **given}

    refs: list[Ref] = []
    for kind, (key, model, name_field) in _SECTIONS.items():
        values = section(key)
        name = values.get(name_field, model.model_fields[name_field].default)
        if isinstance(name, str):
            refs.append((kind, name, (key,), params(kind, values)))
        elif kind == "embodiment" and name is None and "descriptor" in values:
            refs.append((kind, None, (key,), params(kind, values)))
    backbone = section("backbone").get("name", BackboneConfig.model_fields["name"].default)
    if isinstance(data.get("train"), dict) and isinstance(backbone, str):
        refs.append(("trainer", backbone, ("train",), params("trainer", data["train"])))
    consistency = section("consistency")
    segmenter = consistency.get("name", ConsistencyConfig.model_fields["name"].default)
    if consistency.get("segmenter") is not None and isinstance(segmenter, str):
        refs.append(("segmenter", segmenter, ("consistency",), params("segmenter", consistency)))
    operators = section("expand").get("operators")
    for i, op in enumerate(operators if isinstance(operators, list) else []):
        if isinstance(op, dict) and isinstance(op.get("name"), str):
            refs.append(("operator", op["name"], ("expand", "operators", i), params("operator", op)))
    return refs


def _errors(refs: list[Ref], file: str, lines: dict, manager) -> list[ManifestError]:
    from ..plugins import OK, get_manager

    manager = manager or get_manager()
    errors: list[ManifestError] = []
    for kind, name, path, params in refs:
        if kind == "embodiment" and name is None:  # a descriptor: the core's own embodiment
            from ..robot import EmbodimentParams

            errors += _param_errors(EmbodimentParams, params, "embodiment descriptor", kind, path,
                                    file, lines)
            continue
        name_path = _name_path(kind, path)
        where = (file, dotted(name_path))
        try:
            component = manager.get(kind, name)
        except PluginError as exc:
            errors.append(ManifestError(*where, str(exc), line_for(lines, name_path)))
            continue
        if component.status != OK:
            fix = f"; fix with: {component.hint}" if component.hint else ""
            errors.append(ManifestError(*where, f"{kind} {name!r} is unavailable: {component.reason}{fix}",
                                        line_for(lines, name_path)))
            continue
        model = component.params_model()
        if model is not None:
            errors += _param_errors(model, params, f"{kind} {name!r}", kind, path, file, lines)
    return sorted(errors, key=lambda e: e.line or 0)


def _name_path(kind: str, path: tuple) -> tuple:
    if kind == "trainer":  # a trainer is looked up by the backbone's name
        return ("backbone", "name")
    if kind == "segmenter":
        return (*path, "name")
    return (*path, _SECTIONS[kind][2] if kind in _SECTIONS else "name")


def _param_errors(model: type[BaseModel], params: dict | None, owner: str, kind: str, path: tuple,
                  file: str, lines: dict) -> list[ManifestError]:
    if params is None:
        return []
    try:
        model.model_validate(params)
    except ValidationError as exc:
        errors = []
        for loc, error in field_errors(exc.errors(), params):
            # fields of the section itself that are passed on as parameters
            top = () if loc and loc[0] in _LIFTED.get(kind, ()) else ("params",)
            field = (*path, *top, *loc)
            errors.append(ManifestError(file, dotted(field), param_message(loc, error, owner, model),
                                        line_for(lines, field)))
        return errors
    return []
