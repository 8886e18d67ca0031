"""The manifest's schema: pydantic models of every section, and the path types they use.

Unknown keys are errors. Relative paths resolve against the manifest's folder, passed as
``base`` in the validation context; ``check_files: False`` in the context skips the checks
that look at the file system (inputs exist, outputs can be made). Counts and sizes have upper
bounds no real task reaches, so that a typo (``per_seed: 1000000000``) is an error at once
instead of a run that never ends or a renderer that crashes.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationInfo,
    field_validator,
    model_validator,
)

MANIFEST_VERSION = 1

# upper bounds (see the module docstring); the field descriptions state them
MAX_IMAGE_SIDE = 8192
MAX_PER_SEED = 10_000
MAX_DENOISING_STEPS = 1000
MAX_WINDOW = 4096
MAX_TRAIN_STEPS = 10_000_000
MAX_BATCH_SIZE = 1024
MAX_WORKERS = 1024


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


def folder_problem(path: Path) -> str | None:
    """Why a folder cannot be written at ``path``: it is a file, or cannot be made (None if it can)."""
    if path.exists() and not path.is_dir():
        return f"{path} is a file, not a folder; give a folder path (or move the file)"
    existing = path if path.exists() else next(p for p in path.parents if p.exists())
    if not existing.is_dir():
        return f"{existing} is a file, so {path} cannot be made; choose a path under a folder"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"{existing} is not writable, so nothing can be written to {path}; choose another path"
    return None


def _writable_folder(value: Path, info: ValidationInfo) -> Path:
    value = _resolve(value, info)
    problem = folder_problem(value) if (info.context or {}).get("check_files", True) else None
    if problem:
        raise ValueError(problem)
    return value


#: A path resolved against the manifest's folder that must exist when validated.
ExistingPath = Annotated[Path, AfterValidator(_must_exist)]
#: An output folder resolved against the manifest's folder: a folder, or one that can be made.
OutputFolder = Annotated[Path, AfterValidator(_writable_folder)]


class Strict(BaseModel):
    # validate_default: defaults (paths) are resolved against the manifest folder too
    model_config = ConfigDict(extra="forbid", validate_default=True)


Params = dict[str, Any]


# -- sections ----------------------------------------------------------------------------
class SeedCleaningConfig(Strict):
    """How seed demos are cleaned on read (anchordream/stages/cleaning.py)."""

    repeated_frames: bool = Field(True, description="interpolate repeated (stale) frames")
    longest_repeat: int = Field(3, ge=1, le=100, description="longest run of repeats that is stale")
    moving: float = Field(1e-3, ge=0, description="rad: a jump after repeats larger than this is motion")
    outliers: bool = Field(True, description="interpolate single-frame spikes")
    outlier_threshold: float = Field(0.05, gt=0, description="rad off the neighbours' midpoint")
    limit_tolerance: float = Field(0.02, ge=0, le=0.5, description="rad past a joint limit that is clamped")
    gripper_tolerance: float = Field(0.002, ge=0, le=0.05,
                                     description="metres outside [0, max opening] that are clamped")


class SeedConfig(Strict):
    """Where the seed demonstrations come from."""

    reader: str = Field("lerobot", description="dataset_reader plugin")
    path: ExistingPath = Field(description="seed dataset folder or file")
    episodes: list[int] | None = Field(None, description="episode indices to use; all if omitted")
    task: str | None = Field(None, description="task text, if the dataset has none")
    params: Params = Field(default_factory=dict, description="reader parameters (feature map, ...)")
    cleaning: SeedCleaningConfig = Field(default_factory=SeedCleaningConfig,
                                         description="repeated frames, outliers, readings past limits")


class EmbodimentConfig(Strict):
    """The robot: a registered embodiment by name, or a descriptor file of your own."""

    name: str | None = Field(None, description="embodiment plugin, e.g. piper or panda")
    descriptor: ExistingPath | None = Field(
        None, description="embodiment descriptor (YAML, docs/embodiments.md) instead of a plugin name")
    params: Params = Field(default_factory=dict, description="urdf, mjcf, package_dirs overrides")

    @model_validator(mode="after")
    def _name_or_descriptor(self) -> EmbodimentConfig:
        if (self.name is None) == (self.descriptor is None):
            raise ValueError("give exactly one of name (a registered embodiment) or descriptor (a file)")
        return self

    @property
    def label(self) -> str:
        """What errors and outputs call the robot: the plugin name or the descriptor's file."""
        return self.name or str(self.descriptor)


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
    width: int = Field(320, gt=0, le=MAX_IMAGE_SIDE, description=f"pixels, at most {MAX_IMAGE_SIDE}")
    height: int = Field(180, gt=0, le=MAX_IMAGE_SIDE, description=f"pixels, at most {MAX_IMAGE_SIDE}")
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
    per_seed: int = Field(10, ge=1, le=MAX_PER_SEED,
                          description=f"new trajectories per seed demo, at most {MAX_PER_SEED}")
    seed: int = Field(0, description="random seed; the same seed gives the same trajectories")
    operators: list[OperatorConfig] = Field(default_factory=list)


class RenderConfig(Strict):
    renderer: str = Field("mujoco", description="renderer plugin")
    params: Params = Field(default_factory=dict)


class GenerationConfig(Strict):
    steps: int = Field(35, ge=1, le=MAX_DENOISING_STEPS,
                       description=f"denoising steps, at most {MAX_DENOISING_STEPS}")
    guidance: float = Field(7.0, ge=0)
    window: int = Field(189, ge=1, le=MAX_WINDOW, description=f"frames per generated window, at most {MAX_WINDOW}")
    condition_frames: Literal[1, 5] = Field(1, description="frames carried into the next window")
    seed: int = 0
    prompt: str | None = Field(None, description="overrides the task text")
    tile_mode: Literal["auto", "1xN", "2x2"] = Field(
        "auto", description="how camera views share one frame (render, generation and training alike)")


class BackboneConfig(Strict):
    name: str = Field("cosmos", description="backbone plugin")
    model: ExistingPath | None = Field(None, description="local diffusers-format model folder")
    lora: list[ExistingPath] = Field(default_factory=list, description="LoRA adapter folders")
    params: Params = Field(default_factory=dict)
    generation: GenerationConfig = Field(default_factory=dict)


class TrainConfig(Strict):
    steps: int = Field(1000, ge=1, le=MAX_TRAIN_STEPS, description=f"optimiser steps, at most {MAX_TRAIN_STEPS}")
    learning_rate: float = Field(1e-4, gt=0)
    batch_size: int = Field(1, ge=1, le=MAX_BATCH_SIZE, description=f"at most {MAX_BATCH_SIZE}")
    lora_rank: int = Field(16, ge=1)
    lora_alpha: float = Field(16, gt=0)
    anchor_init: Literal["copy", "zero"] = "copy"
    output: OutputFolder = Field(Path("train"), description="where checkpoints go (a folder)")
    params: Params = Field(default_factory=dict)


class ConsistencyConfig(Strict):
    """Which generated demos to trust: a robot segmenter, trained on the seed demos (each frame
    labelled by the render of its own trajectory), finds the robot in every generated frame;
    a window's score is the IoU of that mask with the render's, an episode's its worst window's
    (``generated/index.json``, the dataset's provenance)."""

    segmenter: OutputFolder | None = Field(
        None, description="the robot segmenter's folder: `anchordream consistency train` writes it, the "
                          "generate stage scores every video with it; none: no score")
    name: str = Field("unet", description="segmenter plugin")
    params: Params = Field(default_factory=dict, description="the segmenter's parameters (its size, training, device)")
    min_score: float | None = Field(
        None, description="keep only the episodes whose score (worst window's IoU, 0 to 1) is at least this; "
                          "the others are left out of the dataset and listed in the run's summary")

    @field_validator("min_score")
    @classmethod
    def _an_iou(cls, value: float | None) -> float | None:
        if value is not None and not 0 <= value <= 1:
            raise ValueError(f"must be between 0 and 1 (an IoU of robot masks), got {value}; try 0.5")
        return value

    @model_validator(mode="after")
    def _filter_needs_segmenter(self) -> ConsistencyConfig:
        if self.min_score is not None and self.segmenter is None:
            raise ValueError("min_score filters by the robot segmenter's score, but no segmenter is set: set "
                             "consistency.segmenter (a folder `anchordream consistency train` writes) or remove "
                             "min_score")
        return self


class OutputConfig(Strict):
    path: OutputFolder = Field(Path("output"), description="output folder")
    writer: str = Field("lerobot", description="dataset_writer plugin")
    params: Params = Field(default_factory=dict)


class ExecutionConfig(Strict):
    executor: str = Field("process", description="executor plugin")
    workers: int | None = Field(None, ge=1, le=MAX_WORKERS,
                                description=f"parallel workers, at most {MAX_WORKERS}; CPU count if omitted")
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
    consistency: ConsistencyConfig = Field(default_factory=dict,
                                           description="scoring generated videos against their renders")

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
        """(kind, name, field path of its section, params) for every plugin the task uses."""
        refs: list[tuple[str, str, tuple, dict]] = [
            ("dataset_reader", self.seed.reader, ("seed",), self.seed.params),
            ("renderer", self.render.renderer, ("render",), self.render.params),
            ("backbone", self.backbone.name, ("backbone",), self.backbone_params()),
            ("dataset_writer", self.output.writer, ("output",), self.output.params),
            ("executor", self.execution.executor, ("execution",), self.executor_params()),
        ]
        if self.embodiment.name is not None:  # a descriptor file needs no plugin
            refs.insert(1, ("embodiment", self.embodiment.name, ("embodiment",), self.embodiment.params))
        if self.train is not None:
            refs.append(("trainer", self.backbone.name, ("train",), self.train.params))
        if self.consistency.segmenter is not None:
            refs.append(("segmenter", self.consistency.name, ("consistency",), self.consistency.params))
        for i, op in enumerate(self.expand.operators):
            refs.append(("operator", op.name, ("expand", "operators", i), op.params))
        return refs
