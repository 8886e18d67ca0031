"""The embodiment descriptor: a YAML file naming a robot's joints, frames, gripper and cameras.

The format is documented in ``docs/embodiments.md``. It points at the robot's URDF (and
optionally its MJCF); everything else about the robot is read from there. The optional
``recording:`` key (:class:`~anchordream.recording.RecordingSpec`) says how datasets recorded
on the robot store its joints, gripper and actions, so readers need no mapping of their own.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ..config.schema import CameraConfig
from ..errors import EmbodimentError
from ..recording import RecordingSpec

DESCRIPTOR_VERSION = 1


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class FrameSpec(_Strict):
    """A named frame rigidly attached to a link: ``link`` then translate ``xyz``, rotate ``rpy``."""

    link: str
    xyz: Vector3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: Vector3 = Field(default_factory=lambda: [0.0, 0.0, 0.0], description="URDF roll-pitch-yaw")


class GripperJoint(_Strict):
    """One finger joint: ``value = offset + scale * opening_width``."""

    name: str
    scale: float
    offset: float = 0.0


class GripperSpec(_Strict):
    joints: list[GripperJoint] = Field(min_length=1)
    max_opening: float = Field(gt=0, description="widest opening between the fingers, metres")


class CollisionSpec(_Strict):
    allowed_pairs: list[Annotated[list[str], Field(min_length=2, max_length=2)]] = Field(
        default_factory=list,
        description="link pairs never checked (adjacent links are always allowed)")
    table_height: float | None = Field(0.0, description="table plane z in the base frame; null: no table")
    table_ignore: list[str] = Field(default_factory=list, description="links that rest on the table")


class IKSpec(_Strict):
    """The robot's default IK weights (``Kinematics.ik``); a call or the ``ik`` operator may override them."""

    pos_weight: float = Field(1.0, gt=0)
    rot_weight: float | Vector3 = Field(
        1.0, description="one weight, or three about the x, y, z axes of the IK frame; 0 leaves that rotation free")
    rot_axes: str | None = Field(None, description="link or frame whose axes rot_weight refers to; null: the IK frame's")


class Descriptor(_Strict):
    format: Literal[1] = Field(description="descriptor format version")
    name: str
    description: str = ""
    urdf: str = Field(description="path relative to the descriptor, or python://<package>/<path>")
    mjcf: str | None = Field(None, description="same forms; generated from the URDF when omitted")
    package_dirs: list[str] = Field(default_factory=list, description="where package:// meshes resolve")
    joints: list[str] = Field(min_length=1, description="arm joints, in the order of q")
    home: list[float]
    velocity_limits: list[float] | None = Field(None, description="rad/s; from the URDF if omitted")
    frames: dict[str, FrameSpec]
    gripper: GripperSpec | None = None
    visual_links: list[str] = Field(min_length=1)
    collision: CollisionSpec = Field(default_factory=CollisionSpec)
    cameras: list[CameraConfig] = Field(default_factory=list)
    ik: IKSpec = Field(default_factory=IKSpec, description="default IK weights (a 5-joint arm frees one rotation)")
    recording: RecordingSpec | None = Field(
        None, description="how the robot's usual recorder (LeRobot's driver) stores state and action: "
                          "the readers' defaults for datasets recorded on it")


class EmbodimentParams(_Strict):
    """What a manifest's ``embodiment.params`` may override (a vendor's own mesh URDF)."""

    urdf: Path | None = Field(None, description="robot URDF to use instead of the bundled one")
    mjcf: Path | None = Field(None, description="MJCF to use; generated from the URDF if omitted")
    package_dirs: list[Path] = Field(default_factory=list, description="where its package:// meshes are")


def resolve_location(value: str, base: Path) -> Path:
    """A descriptor path: ``python://pkg/sub/file`` is inside an installed package."""
    if value.startswith("python://"):
        package, _, rest = value.removeprefix("python://").partition("/")
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            raise EmbodimentError(f"{value}: Python package {package!r} is not installed; "
                                  f"pip install {package}")
        return Path(next(iter(spec.submodule_search_locations))) / rest
    path = Path(value).expanduser()
    return path if path.is_absolute() else base / path


def load_descriptor(path: Path) -> Descriptor:
    """Read and validate a descriptor; errors name the file and the field."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise EmbodimentError(f"cannot read embodiment descriptor {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise EmbodimentError(f"{path}: invalid YAML: {exc}") from None
    try:
        return Descriptor.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"]) or "(root)"
        raise EmbodimentError(f"{path} [{loc}]: {first['msg']}") from None
