"""``retime``: slow what the joints cannot follow, instead of rejecting it.

After IK a transition planned in Cartesian space may ask a joint for more than it can give
(near PiPER's wrist singularity joint 6 needs 3 to 6 rad/s for a few frames). Every segment
whose joint velocity exceeds ``velocity_scale`` x the embodiment's limits, or whose joint
acceleration exceeds ``max_acceleration``, gets a new time law along the same joint path:
the time-optimal one under those limits and never faster than the original (TOPP-RA,
`toppra`_), so the segment keeps its timing except where a limit needs it slowed, entering
and leaving at the speed of its neighbours (the junctions keep their velocity), resampled
at the trajectory's frame rate. The gripper follows the same time law. Segments within the limits,
object segments included, keep their timing; a retimed segment only ever gets longer.

What was retimed is counted in the expansion report (``counts``) and recorded in the
trajectory's provenance (``retime``). A segment TOPP-RA finds no time law for (its
boundary already past a limit) stays as it is, for the feasibility check to reject.

.. _toppra: https://github.com/hungpham2511/toppra
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..trajectory import KeyState, Segment, Trajectory
from .base import ExpandContext


class RetimeParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    velocity_scale: float = Field(0.95, gt=0, le=1.0,
                                  description="fraction of the embodiment's velocity limits to retime to")
    max_acceleration: float = Field(25.0, gt=0, description="rad/s^2, every joint")
    gripper_speed: float = Field(0.5, gt=0, description="m/s of opening change the time law allows")


def _over(q: np.ndarray, fps: float, vlim: np.ndarray, alim: float) -> bool:
    if len(q) < 2:
        return False
    if np.any(np.abs(np.diff(q, axis=0)) * fps > vlim):
        return True
    return len(q) > 2 and bool(np.any(np.abs(np.diff(q, n=2, axis=0)) * fps ** 2 > alim))


def time_law(waypoints: np.ndarray, fps: float, vlim: np.ndarray, alim: np.ndarray,
             boundary_speed: tuple[float, float]) -> np.ndarray | None:
    """``waypoints`` (k, d) sampled at ``fps``, resampled at ``fps`` along the time-optimal
    parametrisation of the same path under ``vlim`` and ``alim`` (per dimension), entering
    and leaving at ``boundary_speed`` times the original speed; None when there is none."""
    import toppra
    import toppra.algorithm
    import toppra.constraint

    toppra.setup_logging("CRITICAL")
    ss = np.arange(len(waypoints)) / fps
    path = toppra.SplineInterpolator(ss, waypoints)
    constraints = [toppra.constraint.JointVelocityConstraint(np.stack([-vlim, vlim], axis=1)),
                   toppra.constraint.JointAccelerationConstraint(np.stack([-alim, alim], axis=1))]
    grid = np.linspace(0.0, ss[-1], max(2 * len(waypoints), 20))
    solver = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    try:
        trajectory = solver.compute_trajectory(*boundary_speed)
    except Exception:  # toppra raises on numerically degenerate paths
        return None
    if trajectory is None:
        return None
    duration = float(trajectory.duration)
    n = max(len(waypoints) - 1, math.ceil(duration * fps - 1e-9))
    # never faster than optimal: n frames at fps last at least the optimal duration
    return np.asarray(trajectory(np.linspace(0.0, duration, n + 1)))


class Retime:
    name = "retime"
    Params = RetimeParams

    def __init__(self, **params):
        self.params = RetimeParams(**params)

    def __call__(self, trajectories: list[Trajectory], context: ExpandContext) -> list[Trajectory]:
        emb = context.require_embodiment(self.name)
        return [self.retime(t, emb, context) for t in trajectories]

    def retime(self, traj: Trajectory, emb, context: ExpandContext) -> Trajectory:
        p = self.params
        if traj.ee_path is not None:
            from ..errors import AnchorDreamError

            raise AnchorDreamError("retime works on joints: put it after the ik operator")
        fps = traj.fps
        vlim = emb.velocity_limits * p.velocity_scale
        # the gripper rides along, and so does the original frame index (exact: a line): at
        # most fps frames a second, the new time law is never faster than the old one, so a
        # segment slows only where a limit needs it; the index also places the key states
        limits_v = np.concatenate([vlim, [p.gripper_speed, fps]])
        limits_a = np.concatenate([np.full(emb.dof, p.max_acceleration), [50 * p.gripper_speed, 1e9]])
        frames = np.arange(len(traj), dtype=np.float64)
        state = np.concatenate([traj.joints, traj.gripper[:, None], frames[:, None]], axis=1)
        pieces, segments, shift, done = [], [], 0, []
        original = traj.segments or [Segment(0, len(traj))]
        for seg in original:
            # the segment and the frames that join it to its neighbours
            lo, hi = max(seg.start - 1, 0), min(seg.end + 1, len(traj))
            piece = state[seg.start:seg.end]
            # each step is checked once: the segment's own and the one into the next segment
            if _over(traj.joints[seg.start:hi], fps, vlim * 1.0001, p.max_acceleration * 1.0001):
                new = time_law(state[lo:hi], fps, limits_v, limits_a, (1.0, 1.0))
                if new is None:  # e.g. a boundary past the limit: try from rest
                    new = time_law(state[lo:hi], fps, limits_v, limits_a, (0.0, 0.0))
                if new is not None:
                    new = new[(seg.start - lo):len(new) - (hi - seg.end)]
                    done.append({"kind": seg.kind, "start": seg.start, "frames": [len(piece), len(new)]})
                    context.count(f"retimed {'transitions' if seg.kind == 'free' else 'object segments'}")
                    context.count("retimed seconds added", (len(new) - len(piece)) / fps)
                    piece = new
            segments.append(Segment(seg.start + shift, seg.start + shift + len(piece), seg.kind,
                                    seg.object, seg.source, seg.source_start))
            shift += len(piece) - len(seg)
            pieces.append(piece)
        if not done:
            return traj.replace(provenance=traj.with_step(self.name, p.model_dump()))
        context.count("retimed trajectories")
        state = np.concatenate(pieces)
        keys = [KeyState(int(np.argmin(np.abs(state[:, -1] - key.frame))), key.name, key.object_pose,
                         key.object) for key in traj.key_states]
        prov = traj.with_step(self.name, p.model_dump())
        prov["retime"] = done
        # the spline through the readings may swing a hair past the gripper's range
        gripper = np.clip(state[:, -2], 0.0, emb.max_opening)
        return traj.replace(joints=state[:, :-2], gripper=gripper, segments=segments,
                            key_states=keys, provenance=prov)
