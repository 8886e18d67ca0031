"""``ik``: joint trajectories for the planned TCP path, warm-started and continuous.

The whole path goes through the embodiment's trajectory IK: the first waypoint from the
trajectory's own first configuration (the seed's, which stitching keeps), every later one
from the last solution, a joint step beyond ``max_joint_step`` counting as a branch flip.
A path that cannot be followed is rejected as ``ik_error``; a solved one gets its joints,
loses its planned path, and records its largest IK errors in provenance (``ik``), which
the feasibility check reads again from the saved file.
"""

from __future__ import annotations

import time

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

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
                                       restarts=p.restarts, seed=0)
            if not result.success:
                context.reject(REASON)
                continue
            prov = traj.with_step(self.name, p.model_dump())
            prov["ik"] = {"max_pos_err": float(np.nanmax(result.pos_err)),
                          "max_rot_err": float(np.nanmax(result.rot_err)),
                          "iterations": int(result.iterations)}
            out.append(traj.replace(joints=result.q, ee_path=None, provenance=prov))
        context.timings[self.name] += time.perf_counter() - started
        return out
