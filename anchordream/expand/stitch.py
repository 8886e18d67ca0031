"""``stitch``: rebuild the free-space transitions between (moved) object segments.

Each free segment becomes a new motion from the pose where the previous segment ends to the
pose where the next one starts, continuous there in position, velocity and acceleration
(:func:`profile`: quintics in position and in the rotation vector relative to the start
pose), whose velocity and acceleration are those of the adjacent segments (a quadratic
fitted on ``boundary_frames`` of them, which the seed's sensor noise does not throw off). A junction is then as smooth as the seed's own motion: a
seed moving through the junction keeps moving.

A transition takes the fewest frames that keep its peak TCP speed within ``max_speed``, its
turn rate within ``max_turn_rate``, its acceleration and jerk within ``max_acceleration``
and ``max_jerk`` (by default the seed's own 99th percentiles, measured on its smoothed path
inside its segments) and its path within ``max_overshoot`` of the box of its two ends, and
lasts at least ``min_duration``; a boundary already faster than a bound raises that bound
to it. When no duration fits (or the robot cannot follow it), the trajectory's first or last
frame (not a junction) gives up its motion first, then the boundary accelerations are left out
(C1), then the boundary velocities are carried on over the whole move at a half or a quarter
(C0), then the boundary motion is matched only near the junctions (C2 local:
:func:`local_profile`), and last the transition goes from rest to rest (C0). Carrying the
motion on over the whole move, even in part, comes first because a held object then keeps
rising as the seed's did: matched only near the junction, a lift flattens into a near-straight
line, which on robosuite's PickPlaceCan cut through the bin's wall (replayed task success 93%
-> 13% when local junctions came before C1 and C0). A C0 junction does not stop and
go: the object segment there is eased (its own path, resampled so that its speed ramps
from the part the transition carries to its own, within the same acceleration and jerk
bounds: :func:`~.poses.eased_frames`), and the junction is listed as "C0 eased". The
trajectory's provenance lists which each junction got (``junctions``) and the segments
eased, by index, with their frames before and after (``eased``). The first free segment starts at the seed's first pose and
the last one ends at its last pose, so every expanded trajectory starts and ends where its
seed did. The warm-start joints and the gripper are interpolated with a min-jerk profile.

Joint limits are not known here (IK comes later): the ``retime`` operator slows what the
joints cannot follow.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from pydantic import BaseModel, ConfigDict, Field

from ..errors import AnchorDreamError
from ..trajectory import KeyState, Segment, Trajectory
from .base import ExpandContext
from .poses import boundary_state, eased_frames, min_jerk, quintic, resample, resample_poses, tcp_path

#: floors of the seed-derived bounds, for seeds that barely move
MIN_ACCELERATION, MIN_JERK = 0.2, 2.0


class StitchParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    max_speed: float = Field(0.25, gt=0, description="peak TCP speed of a transition, m/s")
    max_turn_rate: float = Field(1.5, gt=0, description="peak TCP turn rate, rad/s")
    max_acceleration: float | None = Field(
        None, gt=0, description="peak TCP acceleration, m/s^2; the seed's 99th percentile if omitted")
    max_jerk: float | None = Field(
        None, gt=0, description="peak TCP jerk, m/s^3; the seed's 99th percentile if omitted")
    min_duration: float = Field(0.3, ge=0, description="shortest transition, seconds")
    max_duration: float = Field(10.0, gt=0, description="longest transition, seconds")
    max_overshoot: float = Field(0.03, gt=0, description="metres a transition may swing out of "
                                 "the box of its two ends (a third of it downwards, three times upwards)")
    boundary_frames: int = Field(5, ge=2, description="frames of a segment its boundary velocity "
                                 "and acceleration are fitted on")


def seed_motion_limits(path: np.ndarray, segments: list[Segment], fps: float) -> tuple[float, float]:
    """99th percentiles of TCP acceleration and jerk (m/s^2, m/s^3) inside the segments of
    ``path``, on a Savitzky-Golay smoothed path (finite differences of raw readings measure the
    sensor noise, amplified by fps^3)."""
    from scipy.signal import savgol_filter

    window = max(5, int(round(fps / 5)) | 1)
    acc, jerk = [], []
    for seg in segments:
        xyz = path[seg.start:seg.end, :3, 3]
        if len(xyz) < 2 * window:
            continue
        inner = slice(window // 2, len(xyz) - window // 2)  # the padded ends would invent motion
        for out, deriv in ((acc, 2), (jerk, 3)):
            values = savgol_filter(xyz, window, 3, deriv=deriv, delta=1 / fps, axis=0, mode="nearest")
            out.append(np.linalg.norm(values[inner], axis=1))
    if not acc:
        return MIN_ACCELERATION, MIN_JERK
    return (max(float(np.percentile(np.concatenate(acc), 99)), MIN_ACCELERATION),
            max(float(np.percentile(np.concatenate(jerk), 99)), MIN_JERK))


class _Boundary:
    """Pose, linear and angular (body frame) velocity and acceleration at a junction."""

    def __init__(self, path: np.ndarray, frames: range, fps: float, at_end: bool):
        window = path[frames.start:frames.stop]
        ref = window[-1] if at_end else window[0]
        self.pose = ref
        self.v, self.a = boundary_state(window[:, :3, 3], fps, at_end)
        rotvecs = np.array([pin.log3(ref[:3, :3].T @ R) for R in window[:, :3, :3]])
        self.w, self.alpha = boundary_state(rotvecs, fps, at_end)


#: seconds over which a boundary acceleration is eased out (C2 junctions)
EASE = 0.2


def profile(x0: np.ndarray, v0: np.ndarray, a0: np.ndarray, x1: np.ndarray, v1: np.ndarray,
            a1: np.ndarray, T: float, t: np.ndarray) -> np.ndarray:
    """(len(t), d): from state (x0, v0, a0) to (x1, v1, a1) in ``T`` seconds, continuous in
    position, velocity and acceleration. The boundary accelerations are eased out over at most
    ``EASE`` seconds at each end (short quintics to the boundary velocity with no acceleration),
    and a quintic with zero boundary accelerations joins the two: one quintic through the same
    boundary values would carry the accelerations over the whole move and, on a long one,
    swing far out of its way."""
    if not (a0.any() or a1.any()):
        return quintic(x0, v0, a0, x1, v1, a1, T, t)
    ease = min(EASE, T / 4)
    va, vb = v0 + a0 * ease / 2, v1 - a1 * ease / 2
    xa = x0 + v0 * ease + a0 * ease ** 2 / 3
    xb = x1 - v1 * ease + a1 * ease ** 2 / 3
    zero = np.zeros_like(a0)
    out = np.empty((len(t), len(x0)))
    head, tail = t <= ease, t >= T - ease
    middle = ~head & ~tail
    out[head] = quintic(x0, v0, a0, xa, va, zero, ease, t[head])
    out[middle] = quintic(xa, va, zero, xb, vb, zero, T - 2 * ease, t[middle] - ease)
    out[tail] = quintic(xb, vb, zero, x1, v1, a1, ease, t[tail] - (T - ease))
    return out


def local_profile(x0: np.ndarray, v0: np.ndarray, a0: np.ndarray, x1: np.ndarray, v1: np.ndarray,
                  a1: np.ndarray, T: float, t: np.ndarray, blend: float) -> np.ndarray:
    """Like :func:`profile`, but the boundary motion is matched only within ``blend`` seconds
    of each end: the rest-to-rest minimum-jerk move from ``x0`` to ``x1``, plus at each end a
    short quintic that starts (ends) with the boundary velocity and acceleration and vanishes,
    with its derivatives, ``blend`` seconds in. Still continuous in position, velocity and
    acceleration at both junctions, but the boundary velocity moves the path off the straight
    line by at most about 0.2 x velocity x ``blend``, where carrying it over the whole move
    swings it out by centimetres (out of PiPER's reach with a grasp orientation higher up)."""
    zero = np.zeros_like(x0)
    out = quintic(x0, zero, zero, x1, zero, zero, T, t)
    blend = min(blend, T / 2)
    head, tail = t <= blend, t >= T - blend
    out[head] += quintic(zero, v0, a0, zero, zero, zero, blend, t[head])
    out[tail] += quintic(zero, zero, zero, zero, v1, a1, blend, t[tail] - (T - blend))
    return out


#: seconds over which a local (C2) junction matches the boundary motion, tried in turn when
#: carrying it over the whole transition does not fit
BLENDS = (0.6, 0.4)


def _fits(n: int, start: _Boundary, end: _Boundary, r1: np.ndarray, jlog: np.ndarray, fps: float,
          bounds: tuple[float, ...], box: tuple[np.ndarray, np.ndarray],
          keep: tuple[tuple[float, float], tuple[float, float]],
          blend: float | None = None) -> tuple[float, np.ndarray, np.ndarray]:
    """(worst bound ratio, positions (n+1, 3), rotation vectors (n+1, 3)) of an n-step
    transition; ``keep`` scales the boundary velocity and acceleration at its start and at
    its end (1: matched, 0: from or to rest); ``blend``: matched only that close to the
    ends (:func:`local_profile`)."""
    T, t = n / fps, np.arange(n + 1) / fps
    (kv, ka), (ev, ea) = keep
    shape = profile if blend is None else (lambda *a: local_profile(*a, blend=blend))
    xyz = shape(start.pose[:3, 3], kv * start.v, ka * start.a, end.pose[:3, 3], ev * end.v, ea * end.a, T, t)
    rot = shape(np.zeros(3), kv * start.w, ka * start.alpha, r1, ev * jlog @ end.w, ea * jlog @ end.alpha, T, t)
    speed, acc, jerk, turn = bounds
    lo, hi = box
    outside = max(0.0, float((lo - xyz).max()), float((xyz - hi).max()))
    worst = max(np.linalg.norm(np.diff(xyz, axis=0), axis=1).max() * fps / speed,
                np.linalg.norm(np.diff(rot, axis=0), axis=1).max() * fps / turn,
                0.0 if outside == 0.0 else 1.0 + outside)
    if n >= 2:
        worst = max(worst, np.linalg.norm(np.diff(xyz, n=2, axis=0), axis=1).max() * fps ** 2 / acc)
    if n >= 3:
        worst = max(worst, np.linalg.norm(np.diff(xyz, n=3, axis=0), axis=1).max() * fps ** 3 / jerk)
    return worst, xyz, rot


def _fewest_frames(evaluate, lo: int, hi: int):
    """The fewest frames in [lo, hi] whose transition keeps within the bounds (a longer one
    is gentler, until its boundary motion swings it out): grow geometrically to the first
    that fits, then bisect back. Returns (worst ratio, n, xyz, rot) of that one, or of the
    closest to the bounds when none fits."""
    best, n, prev = None, lo, lo - 1
    while True:
        worst, xyz, rot = evaluate(n)
        if best is None or worst < best[0]:
            best = (worst, n, xyz, rot)
        if worst <= 1.0 or n >= hi:
            break
        prev, n = n, min(hi, max(n + 1, int(n * 1.25)))
    if best[0] > 1.0:
        return best
    low, high = prev, best[1]
    while high - low > 1:
        mid = (low + high) // 2
        worst, xyz, rot = evaluate(mid)
        if worst <= 1.0:
            high, best = mid, (worst, mid, xyz, rot)
        else:
            low = mid
    return best


def _attempts(open_start: bool, open_end: bool):
    """(keep at the start, keep at the end, blend, kind) in the order tried: the motion
    carried on at both ends; then an open end (the trajectory's first or last frame: no
    junction there) from or to rest; then, at the junctions, the accelerations left out (C1)
    and the velocities carried on at a half or a quarter (C0), all over the whole move; then
    the motion matched within a blend of the junctions (C2 local); last, rest to rest (C0)."""
    rest, full = (0.0, 0.0), (1.0, 1.0)
    yield full, full, None, "C2"
    if open_start or open_end:
        yield rest if open_start else full, rest if open_end else full, None, "C2"
    for keep, kind in (((1.0, 0.0), "C1"), ((0.5, 0.0), "C0"), ((0.25, 0.0), "C0")):
        yield rest if open_start else keep, rest if open_end else keep, None, kind
    for blend in BLENDS:
        yield rest if open_start else full, rest if open_end else full, blend, "C2 local"
    yield rest, rest, None, "C0"


class Transition(NamedTuple):
    poses: np.ndarray            #: (n+1, 4, 4), both ends included
    joint: str                   #: how it joins its neighbours: "C2", "C2 local", "C1", "C0", ...
    carried: tuple[float, float]  #: the fraction of the boundary velocity carried at its start, end


def transition(start: _Boundary, end: _Boundary, fps: float, p: StitchParams,
               motion: tuple[float, float], reachable=None, open_start: bool = False,
               open_end: bool = False) -> Transition:
    """The transition from ``start`` to ``end``: its (n+1, 4, 4) poses, both included, the
    fractions of the boundary velocities it carries on, and how its junctions join: "C2"
    (position, velocity and acceleration continuous); "C1" (the boundary accelerations left
    out: no C2 transition kept within the bounds or the robot's reach); "C0" (the boundary
    velocities carried on at a half or a quarter, e.g. a fast lift with little room above
    it); "C2 local" (the boundary motion matched only within a blend of the junctions, when
    even a quarter of it carried over the whole move leaves the bounds or the reach); "C0"
    with nothing carried (rest to rest, the last resort); "bounds exceeded" (the closest to
    the bounds, when not even that fits). ``open_start`` / ``open_end``: that end is the trajectory's first / last frame, not
    a junction, and gives up its motion first (a seed whose recording starts in motion then
    starts the expanded one at rest)."""
    r1 = pin.log3(start.pose[:3, :3].T @ end.pose[:3, :3])
    jlog = pin.Jlog3(pin.exp3(r1))
    acc, jerk = motion

    def bound(limit: float, at_start: np.ndarray, at_end: np.ndarray) -> float:
        return max(limit, 1.02 * float(np.linalg.norm(at_start)), 1.02 * float(np.linalg.norm(at_end)))

    bounds = (bound(p.max_speed, start.v, end.v), bound(p.max_acceleration or acc, start.a, end.a),
              p.max_jerk or jerk, bound(p.max_turn_rate, start.w, end.w))
    a, b = start.pose[:3, 3], end.pose[:3, 3]
    # the path stays in the box of its two ends, give or take max_overshoot (a third of it
    # downwards, where the table is; three times upwards, where a lift carries on)
    o = p.max_overshoot
    box = (np.minimum(a, b) - [o, o, o / 3], np.maximum(a, b) + [o, o, 3 * o])
    dist = float(np.linalg.norm(b - a))
    lo = max(1, math.ceil(fps * max(p.min_duration, dist / bounds[0], np.linalg.norm(r1) / bounds[3])))
    hi = max(lo, math.ceil(fps * p.max_duration))
    def poses_of(xyz: np.ndarray, rot: np.ndarray) -> np.ndarray:
        poses = np.tile(np.eye(4), (len(xyz), 1, 1))
        poses[:, :3, 3] = xyz
        poses[:, :3, :3] = [start.pose[:3, :3] @ pin.exp3(r) for r in rot]
        poses[0], poses[-1] = start.pose, end.pose
        return poses

    result = None
    for keep_start, keep_end, blend, joint in _attempts(open_start, open_end):
        keep = (keep_start, keep_end)
        found = _fewest_frames(lambda n: _fits(n, start, end, r1, jlog, fps, bounds, box, keep, blend), lo, hi)
        carried = (keep_start[0], keep_end[0])
        if found[0] <= 1.0:
            poses = poses_of(found[2], found[3])
            if keep == ((0.0, 0.0), (0.0, 0.0)) or reachable is None or reachable(poses):
                return Transition(poses, joint, carried)
            continue   # carrying the boundary motion on leaves the robot's reach: carry on less
        if result is None or found[0] < result[0][0]:
            result = (found, carried)
    (worst, n, xyz, rot), carried = result
    return Transition(poses_of(xyz, rot), "bounds exceeded", carried)


def _eased(n: int, fps: float, ease_in: tuple | None, ease_out: tuple | None) -> np.ndarray | None:
    """:func:`~.poses.eased_frames` of an n-frame segment with these ramps (rate, seconds,
    ...), shortened (steeper, still no jump) when they do not fit it; None at worst."""
    for scale in (1.0, 0.5, 0.25):
        ramps = [(r[0], r[1] * scale) if r else None for r in (ease_in, ease_out)]
        if (frames := eased_frames(n, fps, *ramps)) is not None:
            return frames
    return None


class Stitch:
    name = "stitch"
    Params = StitchParams

    def __init__(self, **params):
        self.params = StitchParams(**params)

    def __call__(self, trajectories: list[Trajectory], context: ExpandContext) -> list[Trajectory]:
        return [self.stitch(t, context) for t in trajectories]

    def stitch(self, traj: Trajectory, context: ExpandContext) -> Trajectory:
        if not traj.segments:
            raise AnchorDreamError(f"stitch: trajectory {traj.id!r} has no segments; "
                                   "put the segment operator before it")
        path = traj.ee_path if traj.ee_path is not None else \
            tcp_path(context.require_embodiment(self.name), traj.joints)
        objects = [seg for seg in traj.segments if seg.kind == "object"]
        if not objects:
            context.note(f"stitch: {traj.provenance.get('seed_id', traj.id)!r} has no object "
                         "segment; its path is kept as it is")
            return traj.replace(provenance=traj.with_step(self.name, self.params.model_dump()))
        # [path, joints, gripper, Segment or None for free, ease in, ease out]
        pieces: list[list] = []
        last, fps, k = len(traj) - 1, traj.fps, self.params.boundary_frames
        motion = seed_motion_limits(path, traj.segments, fps)
        acc, jerk = self.params.max_acceleration or motion[0], self.params.max_jerk or motion[1]
        joints_made: list[str] = []
        emb, warm, ease_next = context.embodiment, None, None

        def ending(seg_start: int, frame: int) -> _Boundary:    # the motion arriving at frame
            return _Boundary(path, range(max(seg_start, frame - k + 1), frame + 1), fps, at_end=True)

        def starting(frame: int, seg_end: int) -> _Boundary:    # the motion leaving frame
            return _Boundary(path, range(frame, min(seg_end, frame + k)), fps, at_end=False)

        def reachable(poses: np.ndarray) -> bool:
            # trajectory IK along the candidate (from the seed's joints there, as the ik operator
            # will): a transition that carries its boundary motion on can leave the workspace
            # (PiPER's wrist cannot hold a grasp orientation higher up)
            # (every third pose: the workspace's edge is no sharper than that)
            sparse = poses[np.unique(np.r_[np.arange(0, len(poses), 3), len(poses) - 1])]
            return emb is None or emb.ik_trajectory(sparse, q_seed=warm, frame="tcp", restarts=2,
                                                    max_joint_step=1.5).success

        def ease(boundary: _Boundary, carried: float) -> tuple[float, float, int] | None:
            # a junction whose transition carries only part of the boundary velocity (C0) would
            # stop and go: the object segment slows to (or starts from) that part instead, along
            # its own path, its rate ramped within the transitions' acceleration and jerk bounds
            change = (1.0 - carried) * float(np.linalg.norm(boundary.v))
            if change < 1e-3:
                return None
            return carried, 1.1 * max(1.875 * change / acc, math.sqrt(5.77 * change / jerk)), len(joints_made)

        def bridge(a: int, b: int, start: _Boundary, end: _Boundary, keep_a: bool, keep_b: bool) -> None:
            # keep_a / keep_b: the bridge includes frame a / b, the trajectory's first / last
            nonlocal warm, ease_next
            warm = np.clip(traj.joints[a], emb.lower, emb.upper) if emb is not None else None
            made = transition(start, end, fps, self.params, motion, reachable,
                              open_start=keep_a, open_end=keep_b)
            if not keep_a:
                pieces[-1][5] = ease(start, made.carried[0])
            if not keep_b:
                ease_next = ease(end, made.carried[1])
            joints_made.append(made.joint)
            s = min_jerk(len(made.poses))
            cut = slice(0 if keep_a else 1, len(made.poses) if keep_b else len(made.poses) - 1)
            s, poses = s[cut], made.poses[cut]
            pieces.append([poses, traj.joints[a] + s[:, None] * (traj.joints[b] - traj.joints[a]),
                           traj.gripper[a] + s * (traj.gripper[b] - traj.gripper[a]), None, None, None])

        def seg_of(frame: int) -> Segment:
            return next(seg for seg in traj.segments if seg.start <= frame < seg.end)

        if objects[0].start > 0:
            first = seg_of(0)
            bridge(0, objects[0].start, starting(0, first.end), starting(objects[0].start, objects[0].end),
                   True, False)
        for i, seg in enumerate(objects):
            if i > 0:
                prev = objects[i - 1]
                bridge(prev.end - 1, seg.start, ending(prev.start, prev.end - 1),
                       starting(seg.start, seg.end), False, False)
            pieces.append([path[seg.start:seg.end], traj.joints[seg.start:seg.end],
                           traj.gripper[seg.start:seg.end], seg, ease_next, None])
            ease_next = None
        if objects[-1].end - 1 < last:
            final = seg_of(last)
            bridge(objects[-1].end - 1, last, ending(objects[-1].start, objects[-1].end - 1),
                   ending(final.start, last), False, True)

        paths, joints, grip, new_segs, keys, eased_segments = [], [], [], [], [], []
        eased_junctions: set[int] = set()   # bridges (by index) with a segment eased beside them
        cursor = 0
        for piece_path, piece_joints, piece_grip, seg, ease_in, ease_out in pieces:
            n = len(piece_path)
            if n == 0:
                continue
            at = np.arange(n, dtype=float)   # the frame of the piece each new frame samples
            if ease_in or ease_out:
                eased = _eased(n, fps, ease_in, ease_out)
                if eased is not None:
                    eased_junctions.update(r[2] for r in (ease_in, ease_out) if r)
                    eased_segments.append({"segment": len(new_segs), "frames": [n, len(eased)]})
                    at, n = eased, len(eased)
                    piece_path, piece_joints = resample_poses(piece_path, at), resample(piece_joints, at)
                    piece_grip = resample(piece_grip, at)
            if seg is None:
                new_segs.append(Segment(cursor, cursor + n, "free"))
            else:
                new_segs.append(Segment(cursor, cursor + n, "object", seg.object, seg.source,
                                        seg.source_start))
                keys += [KeyState(int(np.argmin(np.abs(at - (k.frame - seg.start)))) + cursor, k.name,
                                  k.object_pose, k.object)
                         for k in traj.key_states if seg.start <= k.frame < seg.end]
            paths.append(piece_path)
            joints.append(piece_joints)
            grip.append(piece_grip)
            cursor += n
        params = {**self.params.model_dump(),
                  "seed_motion": {"acceleration_p99": round(motion[0], 4), "jerk_p99": round(motion[1], 4)},
                  "junctions": [j + (" eased" if i in eased_junctions else "") for i, j in enumerate(joints_made)],
                  "eased": eased_segments}
        return traj.replace(joints=np.concatenate(joints), gripper=np.concatenate(grip),
                            ee_path=np.concatenate(paths), segments=new_segs, key_states=keys,
                            provenance=traj.with_step(self.name, params))
