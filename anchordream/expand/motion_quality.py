"""How an expanded trajectory moves compared with its seeds: drags, junctions, jerk.

Figures on the TCP path (metres, seconds, the robot base frame), as the expansion benchmark
and the tests read them:

- :func:`held_drag`: how far the TCP moves horizontally while an object is held and the TCP
  is still (after the grasp) or again (before the release) within ``height`` of the grasp's
  height: a held object dragged along the table. The farthest distance from the grasp (or
  release) point, not the path length, which would add up the sensor noise of every frame.
  A seed that lifts before it carries gives about zero.
- :func:`release_slide`: the same after a release, until the open gripper has risen.
- :func:`junction_velocity_change`: the largest frame-to-frame change of the TCP velocity
  vector at the frames around segment boundaries (a stop-and-go junction shows here).
- :func:`velocity_changes` and :func:`jerk`: the same change, and the jerk norm, at every
  frame, for the seeds' own percentiles.
"""

from __future__ import annotations

import numpy as np

from ..trajectory import Trajectory


def tcp_positions(embodiment, traj: Trajectory) -> np.ndarray:
    """(T, 3) TCP positions through the embodiment's FK."""
    return np.asarray(embodiment.fk(traj.joints, frame="tcp"))[:, :3, 3]


def _away_while_low(tcp: np.ndarray, frames: range, height: float, z0: float, origin: np.ndarray) -> float:
    """The farthest horizontal distance from ``origin`` over the run of ``frames`` that stays
    below ``z0 + height`` (the run ends at the first frame above)."""
    farthest = 0.0
    for t in frames:
        if tcp[t, 2] >= z0 + height:
            break
        farthest = max(farthest, float(np.hypot(*(tcp[t, :2] - origin))))
    return farthest


def _events(traj: Trajectory) -> list[tuple[int, str]]:
    return sorted((k.frame, k.name) for k in traj.key_states)


def held_drag(traj: Trajectory, tcp: np.ndarray, height: float = 0.03) -> float:
    """Metres the TCP moves horizontally while holding, within ``height`` of the grasp height:
    from the grasp until it rises, and (backwards) from the release until it was last above."""
    events, total = _events(traj), 0.0
    for i, (frame, name) in enumerate(events):
        if name != "grasp":
            continue
        end = next((f for f, n in events[i + 1:] if n == "release"), len(tcp) - 1)
        z = tcp[frame, 2]
        total += _away_while_low(tcp, range(frame, end + 1), height, z, tcp[frame, :2])
        if end < len(tcp) - 1 or any(n == "release" for _, n in events[i + 1:]):
            total += _away_while_low(tcp, range(end, frame - 1, -1), height, z, tcp[end, :2])
    return total


def release_slide(traj: Trajectory, tcp: np.ndarray, height: float = 0.03) -> float:
    """Metres the TCP moves horizontally after a release until it rises ``height`` above it."""
    return sum(_away_while_low(tcp, range(frame, len(tcp)), height, tcp[frame, 2], tcp[frame, :2])
               for frame, name in _events(traj) if name == "release")


def velocity_changes(tcp: np.ndarray, fps: float) -> np.ndarray:
    """|v[t+1] - v[t]| (m/s) for every pair of consecutive frame-to-frame velocities."""
    velocity = np.diff(tcp, axis=0) * fps
    return np.linalg.norm(np.diff(velocity, axis=0), axis=1)


def jerk(tcp: np.ndarray, fps: float) -> np.ndarray:
    """Norm of the TCP jerk (m/s^3) by third differences."""
    return np.linalg.norm(np.diff(tcp, n=3, axis=0), axis=1) * fps ** 3


def junction_velocity_change(traj: Trajectory, tcp: np.ndarray) -> float:
    """The largest velocity change (m/s) between consecutive frames around a segment boundary."""
    changes = velocity_changes(tcp, traj.fps)
    # changes[t] compares the steps t -> t+1 and t+1 -> t+2; a boundary at frame b (its first
    # frame) is crossed by the step b-1 -> b
    near = {t for seg in traj.segments[1:] for t in range(seg.start - 3, seg.start + 1)
            if 0 <= t < len(changes)}
    return float(max((changes[t] for t in near), default=0.0))
