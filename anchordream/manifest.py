"""The task manifest: one YAML file describing a whole synthesis job.

The YAML is loaded safely, parsed into the pydantic models below, and every error is one
line naming the file, the line, the field path and what is expected. Unknown keys are
errors. Relative paths resolve against the manifest's folder. Plugin names and plugin
parameters are checked against the registries by :func:`check_plugins` (each plugin
validates its own parameters with its own pydantic model).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    PrivateAttr,
    ValidationInfo,
    model_validator,
)

from .errors import ManifestError, PluginError

MANIFEST_VERSION = 1


# -- paths -------------------------------------------------------------------------------
def _resolve(value: Path, info: ValidationInfo) -> Path:
    base = (info.context or {}).get("base")
    value = Path(value).expanduser()
    if base is not None and not value.is_absolute():
        value = Path(base) / value
    return value


def _must_exist(value: Path, info: ValidationInfo) -> Path:
    value = _resolve(value, info)
    if (info.context or {}).get("check_files", True) and not value.exists():
        raise ValueError(f"file or folder not found: {value}")
    return value


#: A path resolved against the manifest's folder.
RelPath = Annotated[Path, AfterValidator(_resolve)]
#: A path resolved against the manifest's folder that must exist when validated.
ExistingPath = Annotated[Path, AfterValidator(_must_exist)]


class Strict(BaseModel):
    # validate_default: defaults (paths) are resolved against the manifest folder too
    model_config = ConfigDict(extra="forbid", validate_default=True)


Params = dict[str, Any]


# -- sections ----------------------------------------------------------------------------
class SeedConfig(Strict):
    """Where the seed demonstrations come from."""

    reader: str = Field("lerobot", description="dataset_reader plugin")
    path: ExistingPath = Field(description="seed dataset folder or file")
    episodes: list[int] | None = Field(None, description="episode indices to use; all if omitted")
    task: str | None = Field(None, description="task text, if the dataset has none")
    params: Params = Field(default_factory=dict, description="reader parameters (feature map, ...)")


class EmbodimentConfig(Strict):
    name: str = Field(description="embodiment plugin, e.g. piper or panda")
    params: Params = Field(default_factory=dict)


class Intrinsics(Strict):
    fx: float = Field(gt=0)
    fy: float = Field(gt=0)
    cx: float
    cy: float


Matrix4 = Annotated[list[Annotated[list[float], Field(min_length=4, max_length=4)]],
                    Field(min_length=4, max_length=4)]
Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class CameraConfig(Strict):
    """A pinhole camera; pose in the robot base frame (or of a link), OpenCV axes."""

    name: str
    width: int = Field(320, gt=0)
    height: int = Field(180, gt=0)
    intrinsics: Intrinsics | None = None
    fovy: float | None = Field(None, gt=0, lt=180, description="vertical field of view, degrees")
    pose: Matrix4 | None = Field(None, description="4x4 camera-to-base (or -link) transform")
    position: Vector3 | None = None
    look_at: Vector3 | None = None
    calibration: ExistingPath | None = Field(None, description="YAML/JSON with K and a 4x4 transform")
    attach_to: str | None = Field(None, description="link the camera rides on (wrist camera)")

    @model_validator(mode="after")
    def _one_source_each(self) -> CameraConfig:
        k_sources = [s for s in ("intrinsics", "fovy", "calibration") if getattr(self, s) is not None]
        if len(k_sources) != 1:
            raise ValueError("give exactly one of intrinsics, fovy or calibration "
                             f"(got {', '.join(k_sources) or 'none'})")
        pose_sources = [s for s in ("pose", "position", "calibration") if getattr(self, s) is not None]
        if len(pose_sources) != 1:
            raise ValueError("give exactly one of pose, position (+ look_at) or calibration "
                             f"(got {', '.join(pose_sources) or 'none'})")
        if (self.position is None) != (self.look_at is None):
            raise ValueError("position and look_at go together")
        if self.pose is not None and any(not math.isfinite(v) for row in self.pose for v in row):
            raise ValueError("pose has non-finite values")
        return self


class OperatorConfig(Strict):
    name: str = Field(description="operator plugin")
    params: Params = Field(default_factory=dict)


class ExpandConfig(Strict):
    per_seed: int = Field(10, ge=1, description="new trajectories per seed demo")
    seed: int = Field(0, description="random seed; the same seed gives the same trajectories")
    operators: list[OperatorConfig] = Field(default_factory=list)


class RenderConfig(Strict):
    renderer: str = Field("mujoco", description="renderer plugin")
    params: Params = Field(default_factory=dict)


class GenerationConfig(Strict):
    steps: int = Field(35, ge=1)
    guidance: float = Field(7.0, ge=0)
    window: int = Field(189, ge=1, description="frames per generated window")
    condition_frames: Literal[1, 5] = Field(1, description="frames carried into the next window")
    seed: int = 0
    prompt: str | None = Field(None, description="overrides the task text")


class BackboneConfig(Strict):
    name: str = Field("cosmos", description="backbone plugin")
    model: ExistingPath | None = Field(None, description="local diffusers-format model folder")
    lora: list[ExistingPath] = Field(default_factory=list, description="LoRA adapter folders")
    params: Params = Field(default_factory=dict)
    generation: GenerationConfig = Field(default_factory=dict)


class TrainConfig(Strict):
    steps: int = Field(1000, ge=1)
    learning_rate: float = Field(1e-4, gt=0)
    batch_size: int = Field(1, ge=1)
    lora_rank: int = Field(16, ge=1)
    lora_alpha: float = Field(16, gt=0)
    anchor_init: Literal["copy", "zero"] = "copy"
    output: RelPath = Field(Path("train"), description="where checkpoints go")
    params: Params = Field(default_factory=dict)


class OutputConfig(Strict):
    path: RelPath = Field(Path("output"), description="output folder")
    writer: str = Field("lerobot", description="dataset_writer plugin")
    params: Params = Field(default_factory=dict)


class ExecutionConfig(Strict):
    executor: str = Field("process", description="executor plugin")
    workers: int | None = Field(None, ge=1, description="parallel workers; CPU count if omitted")
    params: Params = Field(default_factory=dict)


class Manifest(Strict):
    """A synthesis task, from seed demos to a synthetic LeRobot dataset."""

    version: Literal[1] = Field(description="manifest format version")
    name: str = Field(description="task name, used in output names")
    task: str | None = Field(None, description="task text for the prompt")
    seed: SeedConfig
    embodiment: EmbodimentConfig
    cameras: list[str | CameraConfig] | None = Field(
        None, description="cameras; a bare name picks one of the embodiment's defaults")
    expand: ExpandConfig = Field(default_factory=dict)
    render: RenderConfig = Field(default_factory=dict)
    backbone: BackboneConfig = Field(default_factory=dict)
    train: TrainConfig | None = None
    output: OutputConfig = Field(default_factory=dict)
    execution: ExecutionConfig = Field(default_factory=dict)

    # where the manifest was read from, and the line of each field (not part of the schema)
    _source: Path | None = PrivateAttr(None)
    _lines: dict = PrivateAttr(default_factory=dict)

    @property
    def source(self) -> Path | None:
        return self._source

    @property
    def base_dir(self) -> Path:
        """The folder relative paths resolve against."""
        return self._source.resolve().parent if self._source else Path.cwd()

    def backbone_params(self) -> dict[str, Any]:
        """What the backbone factory receives: ``params`` plus ``model`` and ``lora`` when set."""
        params = dict(self.backbone.params)
        if self.backbone.model is not None:
            params.setdefault("model", self.backbone.model)
        if self.backbone.lora:
            params.setdefault("lora", list(self.backbone.lora))
        return params

    def executor_params(self) -> dict[str, Any]:
        """What the executor factory receives: ``params`` plus ``workers`` when set."""
        params = dict(self.execution.params)
        if self.execution.workers is not None:
            params.setdefault("workers", self.execution.workers)
        return params

    def plugin_refs(self) -> list[tuple[str, str, tuple, dict]]:
        """(kind, name, field path of the params, params) for every plugin the task uses."""
        refs: list[tuple[str, str, tuple, dict]] = [
            ("dataset_reader", self.seed.reader, ("seed",), self.seed.params),
            ("embodiment", self.embodiment.name, ("embodiment",), self.embodiment.params),
            ("renderer", self.render.renderer, ("render",), self.render.params),
            ("backbone", self.backbone.name, ("backbone",), self.backbone_params()),
            ("dataset_writer", self.output.writer, ("output",), self.output.params),
            ("executor", self.execution.executor, ("execution",), self.executor_params()),
        ]
        if self.train is not None:
            refs.append(("trainer", self.backbone.name, ("train",), self.train.params))
        for i, op in enumerate(self.expand.operators):
            refs.append(("operator", op.name, ("expand", "operators", i), op.params))
        return refs


#: section fields handed to the plugin as parameters (see Manifest.backbone_params / executor_params)
_LIFTED = {"backbone": ("model", "lora"), "executor": ("workers",)}

_NAME_FIELD = {"dataset_reader": "reader", "renderer": "renderer", "dataset_writer": "writer",
               "executor": "executor"}


# -- YAML with line numbers ----------------------------------------------------------------
def _compose(text: str, file: str) -> yaml.Node | None:
    try:
        return yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark else None
        raise ManifestError(file, "", f"invalid YAML: {exc.problem or exc}", line) from None
    except yaml.YAMLError as exc:
        raise ManifestError(file, "", f"invalid YAML: {exc}") from None


def _lines(node: yaml.Node, file: str, path: tuple = (), out: dict | None = None) -> dict:
    """Map each field path to its line; duplicate keys are errors (PyYAML keeps the last)."""
    out = {} if out is None else out
    out[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        seen: dict[Any, int] = {}
        for key_node, value_node in node.value:
            key = key_node.value
            line = key_node.start_mark.line + 1
            if key in seen:
                raise ManifestError(file, _dotted((*path, key)),
                                    f"duplicate key {key!r} (first on line {seen[key]})", line)
            seen[key] = line
            out[(*path, key)] = line
            _lines(value_node, file, (*path, key), out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _lines(item, file, (*path, i), out)
    return out


def _dotted(path: tuple) -> str:
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def _line_for(lines: dict, path: tuple) -> int | None:
    for n in range(len(path), -1, -1):
        if path[:n] in lines:
            return lines[path[:n]]
    return None


def _is_union_tag(part: Any) -> bool:
    """pydantic names union members in error locations ('str', 'CameraConfig', 'function-after[...]')."""
    return isinstance(part, str) and (part[:1].isupper() or "[" in part or part in {"str", "int", "float"})


def _most_specific(errors: list[dict]) -> dict:
    """Of a union's errors ('not a string', 'camera needs ...'), keep the informative one."""
    informative = [e for e in errors if not e["type"].endswith("_type")]
    return (informative or errors)[0]


def _describe(error: dict, model_path: tuple) -> tuple[tuple, str]:
    """Turn one pydantic error into (field path in the YAML, human message)."""
    # pydantic puts union member names (e.g. 'CameraConfig', 'str') in the location
    loc = tuple(p for p in error["loc"] if not _is_union_tag(p))
    kind, msg = error["type"], error["msg"]
    if kind == "extra_forbidden":
        parent = _model_at(loc[:-1])
        known = ", ".join(parent.model_fields) if parent else ""
        return loc, f"unknown key {loc[-1]!r}" + (f"; expected one of: {known}" if known else "")
    if kind == "missing":
        return loc, "required field is missing"
    if kind == "literal_error" and loc == ("version",):
        return loc, f"unsupported manifest version; this toolkit reads version {MANIFEST_VERSION}"
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    got = error.get("input")
    if kind not in {"value_error", "assertion_error"} and not isinstance(got, (dict, list)):
        msg += f" (got {got!r})"
    return loc, msg


def _model_at(path: tuple) -> type[BaseModel] | None:
    model: Any = Manifest
    for part in path:
        if isinstance(part, int):
            continue
        field = getattr(model, "model_fields", {}).get(part)
        if field is None:
            return None
        model = _unwrap_model(field.annotation)
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def _unwrap_model(annotation: Any) -> Any:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _unwrap_model(arg)
        if found is not None:
            return found
    return None


# -- public API ----------------------------------------------------------------------------
def parse_manifest(data: Any, *, file: str = "<manifest>", base: Path | None = None,
                   lines: dict | None = None, check_files: bool = True) -> Manifest:
    """Validate already-loaded data; errors name ``file`` and the line where known."""
    lines = lines or {}
    if not isinstance(data, dict):
        raise ManifestError(file, "", "the manifest must be a YAML mapping (key: value ...)",
                            lines.get(()))
    try:
        manifest = Manifest.model_validate(
            data, context={"base": base, "check_files": check_files})
    except ValidationError as exc:
        loc, msg = _describe(_most_specific(exc.errors()), ())
        raise ManifestError(file, _dotted(loc), msg, _line_for(lines, loc)) from None
    manifest._source = Path(file) if file != "<manifest>" else None
    manifest._lines = lines
    return manifest


def load_manifest(path: str | Path, *, check_files: bool = True) -> Manifest:
    """Read and validate a manifest file (schema and files; see :func:`check_plugins`)."""
    path = Path(path)
    file = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ManifestError(file, "", "manifest not found; check the path") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ManifestError(file, "", f"cannot read manifest: {exc}") from None
    node = _compose(text, file)
    if node is None:
        raise ManifestError(file, "", "the manifest is empty; start from examples/*/manifest.yaml")
    lines = _lines(node, file)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:  # composing succeeded, so this is a constructor error
        raise ManifestError(file, "", f"invalid YAML: {exc}") from None
    return parse_manifest(data, file=file, base=path.resolve().parent, lines=lines,
                          check_files=check_files)


def check_plugins(manifest: Manifest, manager=None) -> None:
    """Every plugin name is known and available, and its parameters pass its own model."""
    from .plugins import get_manager

    manager = manager or get_manager()
    file = str(manifest.source or "<manifest>")
    lines = manifest._lines
    for kind, name, path, params in manifest.plugin_refs():
        # a trainer is looked up by the backbone's name
        name_path = ("backbone", "name") if kind == "trainer" else (*path, _NAME_FIELD.get(kind, "name"))
        try:
            component = manager.get(kind, name)
        except PluginError as exc:
            raise ManifestError(file, _dotted(name_path), str(exc), _line_for(lines, name_path)) from None
        if component.missing or component.plugin.status != "ok":
            raise ManifestError(
                file, _dotted(name_path),
                f"{kind} {name!r} is unavailable: {component.reason}"
                + (f"; fix with: {component.hint}" if component.hint else ""),
                _line_for(lines, name_path))
        try:
            component.validate(params)
        except ValidationError as exc:
            err = exc.errors()[0]
            # fields of the section itself that are passed on as parameters
            top = () if err["loc"][0] in _LIFTED.get(kind, ()) else ("params",)
            loc = (*path, *top, *err["loc"])
            if err["type"] == "extra_forbidden":
                model = component.params_model()
                known = ", ".join(model.model_fields) if model else ""
                msg = f"unknown parameter {err['loc'][-1]!r} for {kind} {name!r}; expected: {known}"
            elif err["type"] == "missing":
                msg = f"{kind} {name!r} needs this parameter"
            else:
                msg = f"{err['msg']} (got {err.get('input')!r})"
            raise ManifestError(file, _dotted(loc), msg, _line_for(lines, loc)) from None


def manifest_schema() -> dict:
    """JSON Schema of the manifest, for editors."""
    schema = Manifest.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "AnchorDream task manifest"
    return schema
