"""``feasibility``: keep only trajectories the robot can execute; say why the others fail.

:func:`check_trajectory` runs every check on one trajectory, as saved (no planning state),
so it can be re-run on a file at any time. The checks, in order, and the reason each
rejects with:

- ``ik_error``: the path was never turned into joints, or IK missed it by more than
  ``ik_pos_tol`` / ``ik_rot_tol`` (as recorded by the ``ik`` operator);
- ``joint_limits``: a joint outside its limits;
- ``velocity_limits``: a joint faster than ``velocity_scale`` x its limit;
- ``acceleration_limits``: a joint accelerating beyond ``max_acceleration``;
- ``discontinuity``: the TCP jumping faster than ``max_tcp_speed`` between two frames;
- ``tcp_acceleration`` / ``tcp_jerk``: the TCP's acceleration or jerk (finite differences
  of its FK path) beyond ``max_tcp_acceleration`` / ``max_tcp_jerk``: a stop-and-go junction
  shows here, where joint bounds let it pass;
- ``gripper_range``: an opening outside ``[0, max_opening]`` of the embodiment;
- ``gripper_rate``: the opening changing faster than ``max_gripper_speed``;
- ``self_collision`` / ``table_collision``: links in contact (URDF collision geometry),
  checked every ``collision_stride`` frames and on the last.

The operator rejects a trajectory with its first failing reason.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..trajectory import Trajectory
from .base import ExpandContext

REASONS = ("ik_error", "joint_limits", "velocity_limits", "acceleration_limits", "discontinuity",
           "tcp_acceleration", "tcp_jerk", "gripper_range", "gripper_rate", "self_collision",
           "table_collision")


class FeasibilityParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    velocity_scale: float = Field(1.0, gt=0, description="fraction of the embodiment's velocity limits")
    max_acceleration: float = Field(30.0, gt=0, description="rad/s^2, every joint")
    max_tcp_speed: float = Field(1.0, gt=0, description="m/s between two frames; more is a jump")
    max_tcp_acceleration: float = Field(10.0, gt=0, description="m/s^2 of the TCP, frame to frame")
    max_tcp_jerk: float = Field(400.0, gt=0, description="m/s^3 of the TCP, frame to frame (sensor "
                                "noise in a seed's readings reaches tens)")
    max_gripper_speed: float = Field(0.5, gt=0, description="m/s of opening change")
    ik_pos_tol: float = Field(1e-3, gt=0, description="metres")
    ik_rot_tol: float = Field(1e-2, gt=0, description="radians")
    collisions: bool = Field(True, description="check self and table collisions")
    table_height: float | None = Field(None, description="table plane z; the embodiment's if omitted")
    collision_stride: int = Field(1, ge=1, description="check every n-th frame (and the last)")


def check_trajectory(traj: Trajectory, embodiment, params: FeasibilityParams | None = None,
                     *, first_only: bool = True) -> list[str]:
    """The reasons ``traj`` is infeasible (empty when it is feasible)."""
    p = params or FeasibilityParams()
    reasons: list[str] = []

    def fail(reason: str) -> bool:
        reasons.append(reason)
        return first_only

    ik = traj.provenance.get("ik", {})
    if traj.ee_path is not None or ik.get("max_pos_err", 0.0) > p.ik_pos_tol \
            or ik.get("max_rot_err", 0.0) > p.ik_rot_tol:
        if fail("ik_error"):
            return reasons
    q = traj.joints
    slack = 1e-9
    if np.any(q < embodiment.lower - slack) or np.any(q > embodiment.upper + slack):
        # FK and collision checks refuse configurations outside the limits
        reasons.append("joint_limits")
        return reasons
    if len(q) > 1:
        vel = np.diff(q, axis=0) * traj.fps
        if np.any(np.abs(vel) > embodiment.velocity_limits * p.velocity_scale) and fail("velocity_limits"):
            return reasons
        if len(q) > 2:
            acc = np.diff(q, n=2, axis=0) * traj.fps ** 2
            if np.any(np.abs(acc) > p.max_acceleration) and fail("acceleration_limits"):
                return reasons
        tcp = embodiment.fk(q, frame="tcp")[:, :3, 3]
        speed = np.linalg.norm(np.diff(tcp, axis=0), axis=1) * traj.fps
        if np.any(speed > p.max_tcp_speed) and fail("discontinuity"):
            return reasons
        for n, bound, reason in ((2, p.max_tcp_acceleration, "tcp_acceleration"), (3, p.max_tcp_jerk, "tcp_jerk")):
            if len(q) > n and np.any(np.linalg.norm(np.diff(tcp, n=n, axis=0), axis=1) * traj.fps ** n > bound) \
                    and fail(reason):
                return reasons
    grip = traj.gripper
    if (np.any(grip < -1e-9) or np.any(grip > embodiment.max_opening + 1e-9)) and fail("gripper_range"):
        return reasons
    if len(grip) > 1 and np.any(np.abs(np.diff(grip)) * traj.fps > p.max_gripper_speed) and fail("gripper_rate"):
        return reasons
    if p.collisions:
        height = "default" if p.table_height is None else p.table_height
        frames = sorted({*range(0, len(q), p.collision_stride), len(q) - 1})
        widths = np.clip(traj.gripper, 0.0, embodiment.max_opening)
        hits = embodiment.collisions_along(q, widths, table_height=height, frames=frames, first=first_only)
        found = {"table_collision" if "table" in pair else "self_collision"
                 for pairs in hits.values() for pair in pairs}
        for reason in ("self_collision", "table_collision"):
            if reason in found and fail(reason):
                return reasons
    return reasons


class Feasibility:
    name = "feasibility"
    Params = FeasibilityParams

    def __init__(self, **params):
        self.params = FeasibilityParams(**params)

    def __call__(self, trajectories: list[Trajectory], context: ExpandContext) -> list[Trajectory]:
        emb = context.require_embodiment(self.name)
        out = []
        for traj in trajectories:
            reasons = check_trajectory(traj, emb, self.params)
            if reasons:
                context.reject(reasons[0])
                continue
            out.append(traj.replace(provenance=traj.with_step(self.name, self.params.model_dump())))
        return out
