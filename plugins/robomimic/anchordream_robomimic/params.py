"""What the manifest maps: which observation keys hold the arm joints and the gripper."""

from __future__ import annotations

import re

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

    @field_validator("joints", "gripper")
    @classmethod
    def _ref(cls, value: str | None) -> str | None:
        if value is not None:
            parse_key(value)
        return value
