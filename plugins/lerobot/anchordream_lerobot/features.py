"""The manifest's map from trajectory fields to dataset features, and the writer's settings.

A feature reference is a feature name with an optional index or slice, ``"observation.state"``,
``"observation.state[6]"`` or ``"observation.state[0:6]"``, so one state vector can hold the
arm joints and the gripper. This module stays light (no lerobot import): ``anchordream
validate`` checks these parameters without loading lerobot.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, field_validator, model_validator

from anchordream.recording import ActionKind, GripperMap, JointMap, RecordingSpec

_REF = re.compile(r"^(?P<name>[^\[\]]+?)(\[(?P<index>-?\d+)\]|\[(?P<start>-?\d*):(?P<stop>-?\d*)\])?$")


def parse_ref(ref: str) -> tuple[str, int | slice | None]:
    m = _REF.match(ref.strip())
    if not m:
        raise ValueError(f"{ref!r} is not a feature reference; write name, name[i] or name[a:b]")
    if m["index"] is not None:
        return m["name"], int(m["index"])
    if m["start"] is not None or m["stop"] is not None:
        return m["name"], slice(int(m["start"]) if m["start"] else None, int(m["stop"]) if m["stop"] else None)
    return m["name"], None


def _form(value: Any) -> str:
    """Which form a mapping is written in, so a bad one is reported in its own form's terms."""
    return "reference" if isinstance(value, str) else "off" if value is False else "map"


JointsParam = Annotated[Annotated[str, Tag("reference")] | Annotated[list[JointMap], Tag("map")],
                        Discriminator(_form)]
GripperParam = Annotated[Annotated[str, Tag("reference")] | Annotated[GripperMap, Tag("map")]
                         | Annotated[Literal[False], Tag("off")], Discriminator(_form)]


class ReaderParams(BaseModel):
    """Unset (null) parameters come from the embodiment descriptor's ``recording:`` (which the
    pipeline passes as ``recording``), else from the defaults in their descriptions."""

    model_config = ConfigDict(extra="forbid")
    joints: JointsParam | None = Field(
        None, description="the arm joints: a feature reference in `unit` (default observation.state[0:-1]), "
                          "or per joint {feature: <element name>, unit, sign, offset} in the embodiment's order")
    unit: Literal["rad", "deg", "millideg"] = Field("rad", description="unit of a `joints` reference")
    state: str | None = Field(None, description="feature the per-joint element names are in "
                                                "(default observation.state)")
    gripper: GripperParam | None = Field(
        None, description="the gripper opening: a feature reference in metres times gripper_scale (default "
                          "observation.state[-1]), or {feature, range: [closed, open]} / {feature, unit}; "
                          "false: none")
    gripper_scale: float = Field(1.0, gt=0, description="dataset gripper units -> metres (reference form)")
    max_opening: float | None = Field(None, gt=0, description="metres a gripper range maps onto "
                                                              "(default: the embodiment's)")
    actions: str | Literal[False] | None = Field(None, description="feature holding the actions "
                                                                   "(default action); false: none")
    action_kind: Literal[ActionKind, "infer"] | None = Field(
        None, description="what the actions are; infer (the default): fitted to the states, residual reported")
    action_joints: list[JointMap] | None = Field(
        None, description="the actions' own per-joint map when it differs from the state's (units, signs)")
    action_gripper: GripperMap | None = Field(None, description="the actions' gripper element and map")
    osc_position_max: float | None = Field(None, gt=0, description="osc_pose: metres per unit input (0.05)")
    osc_rotation_max: float | None = Field(None, gt=0, description="osc_pose: radians per unit input (0.5)")
    robot_type: str | None = Field(None, description="robot type to record (default: the dataset's)")
    cameras: dict[str, str] = Field(default_factory=dict,
                                    description="camera name -> video feature (default: every "
                                                "observation.images.<camera> video feature)")
    repo_id: str | None = Field(None, description="dataset repo id; local/<folder name> if omitted")
    recording: RecordingSpec | None = Field(None, description="the embodiment descriptor's recording: "
                                                              "defaults for the parameters above")

    @field_validator("joints", "gripper", "actions")
    @classmethod
    def _ref(cls, value):
        if isinstance(value, str):
            parse_ref(value)
        return value


#: the 4:2:0 formats SVT-AV1 (LeRobot's default encoder) can encode
SVT_AV1_FORMATS = ("yuv420p", "yuv420p10le")


class VideoEncoding(BaseModel):
    """How the writer encodes each camera's video (LeRobot's ``RGBEncoderConfig``). LeRobot's
    default, SVT-AV1 at 4:2:0 and CRF 30, halves the colour resolution: at 96x96 a saturated
    object a few pixels wide loses much of its colour (robosuite Lift's red cube in generated
    videos: found by a colour detector in 74% of frames before the dataset's encoding, 48% after).
    ``codec: h264, pix_fmt: yuv444p`` keeps colour at full resolution."""

    model_config = ConfigDict(extra="forbid")
    codec: Literal["libsvtav1", "h264", "hevc"] = Field("libsvtav1", description="the encoder")
    pix_fmt: str = Field("yuv420p", description="pixel format: yuv420p (LeRobot's), or yuv444p (h264, hevc) for "
                                                "full-resolution colour")
    crf: int = Field(30, ge=0, le=63, description="quality: lower is better and larger (LeRobot's 30)")

    @model_validator(mode="after")
    def _encodable(self) -> VideoEncoding:
        if self.codec == "libsvtav1" and self.pix_fmt not in SVT_AV1_FORMATS:
            raise ValueError(f"SVT-AV1 encodes {' or '.join(SVT_AV1_FORMATS)} only, not {self.pix_fmt}; for "
                             "full-resolution colour set codec: h264 with pix_fmt: yuv444p")
        if self.codec in ("h264", "hevc") and self.crf > 51:
            raise ValueError(f"{self.codec}'s crf goes up to 51, got {self.crf}")
        return self


class WriterParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    repo_id: str | None = Field(None, description="dataset repo id; local/<folder name> if omitted")
    robot_type: str | None = Field(None, description="robot type stored in meta/info.json; "
                                                  "unset: the one write() is given (the embodiment's)")
    use_videos: bool = Field(True, description="cameras as MP4 videos (else PNG images)")
    video: VideoEncoding | None = Field(None, description="how the videos are encoded (codec, pix_fmt, crf); "
                                                          "unset: LeRobot's default (SVT-AV1, yuv420p, crf 30)")
    overwrite: bool = Field(False, description="replace an existing dataset at the path")
    include_seeds: bool = Field(False, description="copy the seed episodes (frames, videos and all) into "
                                                   "the dataset ahead of the synthetic ones; "
                                                   "meta/anchordream_episodes.json says which is which")
    rewrite_seeds: bool = Field(False, description="with include_seeds: write each seed episode as the synthetic "
                                                   "ones are (its recorded videos; state and action in the "
                                                   "dataset's space, as the seed reader's params read them) "
                                                   "instead of copying it as recorded; needed when the reader's "
                                                   "actions / action_kind give another action space")
