"""What the manifest maps: which observation keys hold the arm joints, the gripper, the
cameras and the objects, and what the recorded actions are."""

from __future__ import annotations

import re
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

#: an observation key with an optional slice: robot0_joint_pos, robot0_joint_pos[0:7]
KEY = re.compile(r"^(?P<key>[A-Za-z0-9_./-]+)(\[(?P<start>-?\d*):(?P<stop>-?\d*)\])?$")


def parse_key(ref: str) -> tuple[str, slice]:
    m = KEY.match(ref.strip())
    if not m:
        raise ValueError(f"{ref!r} is not an observation key; write key or key[a:b]")
    start, stop = m["start"], m["stop"]
    return m["key"], slice(int(start) if start else None, int(stop) if stop else None)


class ReaderParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    joints: str = Field("robot0_joint_pos", description="obs key holding the arm joints (rad)")
    gripper: str | None = Field(
        "robot0_gripper_qpos",
        description="obs key of the finger positions; their absolute values are summed into the opening")
    gripper_scale: float = Field(1.0, gt=0, description="summed finger units -> metres of opening")
    fps: float = Field(20.0, gt=0, description="control rate of the demos (robomimic: 20 Hz)")
    actions: str | None = Field("actions", description="dataset of each demo holding the actions; null: none")
    action_kind: Literal["osc_pose", "delta_ee", "absolute_ee", "absolute_joints", "delta_joints"] = Field(
        "osc_pose", description="what the actions are (robosuite's default controller: osc_pose)")
    osc_position_max: float = Field(0.05, gt=0, description="osc_pose: the controller's output_max, metres")
    osc_rotation_max: float = Field(0.5, gt=0, description="osc_pose: the controller's output_max, radians")
    cameras: dict[str, str] | None = Field(
        None, description="camera -> obs image key; default: every obs/<camera>_image")
    image_convention: Literal["opengl", "opencv"] = Field(
        "opengl", description="opengl: images are stored upside down (robosuite's default) and are flipped; "
                              "opencv: stored upright")
    objects: dict[str, str] | None = Field(
        None, description="object -> obs key prefix with <prefix>_pos and <prefix>_quat (xyzw); default: every "
                          "such pair, else the first 7 values of obs/object as 'object'")

    @field_validator("joints", "gripper")
    @classmethod
    def _ref(cls, value: str | None) -> str | None:
        if value is not None:
            parse_key(value)
        return value
