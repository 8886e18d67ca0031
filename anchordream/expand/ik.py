"""``ik``: joint trajectories for the planned TCP path, warm-started and continuous.

The whole path goes through the embodiment's trajectory IK: the first waypoint from the
trajectory's own first configuration (the seed's, which stitching keeps), every later one
from the last solution, a joint step beyond ``max_joint_step`` counting as a branch flip.
A path that cannot be followed is rejected as ``ik_error``; a solved one gets its joints,
loses its planned path, and records its largest IK errors in provenance (``ik``), which
the feasibility check reads again from the saved file.

``pos_weight`` and ``rot_weight`` weigh the TCP's position and rotation error; left out, the
embodiment's own defaults apply (its descriptor's ``ik:``; a 5-joint SO-101 frees the one
rotation it cannot reach). ``rot_weight`` is one weight or three, about the x, y, z axes of
the TCP frame (or of the link or frame ``rot_axes``); a zero frees that rotation, which is
then neither solved for nor checked.
"""

from __future__ import annotations

import time

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from ..trajectory import Trajectory
from .base import ExpandContext

REASON = "ik_error"


class IKParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    pos_tol: float = Field(1e-4, gt=0, description="metres")
    rot_tol: float = Field(1e-3, gt=0, description="radians")
    max_joint_step: float = Field(0.5, gt=0, description="rad per frame; more is a branch flip")
    max_iters: int = Field(60, ge=1)
    restarts: int = Field(8, ge=0, description="random restarts for the first waypoint only")
    pos_weight: float | None = Field(None, gt=0, description="weight of the position error; "
                                     "null: the embodiment's default")
    rot_weight: float | list[float] | None = Field(
        None, description="weight of the rotation error, one or three (x, y, z axes of the TCP frame; "
                          "0 frees that rotation); null: the embodiment's default")
    rot_axes: str | None = Field(None, description="link or frame whose axes rot_weight refers to; "
                                 "null: the embodiment's default (the TCP's own axes unless it says)")

    @field_validator("rot_weight")
    @classmethod
    def _one_or_three(cls, value):
        if value is not None and (
                (isinstance(value, list) and len(value) != 3) or any(v < 0 for v in np.atleast_1d(value))):
            raise ValueError("give one weight >= 0 or three (about the TCP's x, y, z axes), e.g. [1, 1, 0]")
        return value

    def weights(self) -> dict:
        """The weights given, for the embodiment's IK (the rest stay its defaults)."""
        return {k: v for k, v in (("pos_weight", self.pos_weight), ("rot_weight", self.rot_weight),
                                  ("rot_axes", self.rot_axes)) if v is not None}


class IK:
    name = "ik"
    Params = IKParams

    def __init__(self, **params):
        self.params = IKParams(**params)

    def __call__(self, trajectories: list[Trajectory], context: ExpandContext) -> list[Trajectory]:
        emb = context.require_embodiment(self.name)
        p = self.params
        out = []
        started = time.perf_counter()
        for traj in trajectories:
            if traj.ee_path is None:
                out.append(traj)  # nothing planned: its joints already are the motion
                continue
            seed_q = np.clip(traj.joints[0], emb.lower, emb.upper)
            result = emb.ik_trajectory(traj.ee_path, q_seed=seed_q, frame="tcp",
                                       max_joint_step=p.max_joint_step, pos_tol=p.pos_tol,
                                       rot_tol=p.rot_tol, max_iters=p.max_iters,
                                       restarts=p.restarts, seed=0, **p.weights())
            if not result.success:
                context.reject(REASON)
                continue
            prov = traj.with_step(self.name, p.model_dump(exclude_none=True))  # weights left to the embodiment: unrecorded
            prov["ik"] = {"max_pos_err": float(np.nanmax(result.pos_err)),
                          "max_rot_err": float(np.nanmax(result.rot_err)),
                          "iterations": int(result.iterations)}
            out.append(traj.replace(joints=result.q, ee_path=None, provenance=prov))
        context.timings[self.name] += time.perf_counter() - started
        return out
