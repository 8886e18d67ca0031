"""How an expanded trajectory moves compared with its seeds: drags, junctions, jerk.

Figures on the TCP path (metres, seconds, the robot base frame), as the expansion benchmark
and the tests read them:

- :func:`held_drag`: horizontal TCP travel while an object is held (from its grasp to its
  release) and the TCP is within ``height`` of its grasp height: a held object dragged along
  the table. A seed that lifts before it carries gives about zero.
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


def _travel_below(tcp: np.ndarray, frames: range, height: float, z0: float) -> float:
    inside = [t for t in frames if tcp[t, 2] < z0 + height]
    steps = [np.hypot(*(tcp[b, :2] - tcp[a, :2])) for a, b in zip(inside, inside[1:]) if b == a + 1]
    return float(sum(steps))


def _events(traj: Trajectory) -> list[tuple[int, str]]:
    return sorted((k.frame, k.name) for k in traj.key_states)


def held_drag(traj: Trajectory, tcp: np.ndarray, height: float = 0.03) -> float:
    """Metres of horizontal TCP travel while holding, within ``height`` of the grasp height."""
    events, total = _events(traj), 0.0
    for i, (frame, name) in enumerate(events):
        if name != "grasp":
            continue
        end = next((f for f, n in events[i + 1:] if n == "release"), len(tcp) - 1)
        total += _travel_below(tcp, range(frame, end + 1), height, tcp[frame, 2])
    return total


def release_slide(traj: Trajectory, tcp: np.ndarray, height: float = 0.03) -> float:
    """Metres of horizontal TCP travel after a release until the TCP rises ``height`` above it."""
    total = 0.0
    for frame, name in _events(traj):
        if name != "release":
            continue
        risen = np.flatnonzero(tcp[frame:, 2] >= tcp[frame, 2] + height)
        end = frame + (int(risen[0]) if len(risen) else len(tcp) - 1 - frame)
        total += _travel_below(tcp, range(frame, end + 1), height, tcp[frame, 2])
    return total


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
