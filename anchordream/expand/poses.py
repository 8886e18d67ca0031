"""Rigid-body geometry of expansion: object frames, rigid moves, min-jerk and slerp.

Poses are 4x4 homogeneous matrices in the robot base frame (metres), stacked as (N, 4, 4).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..geometry import matrix_to_quat, quat_to_matrix, rot_z, slerp


def heading(rotation: np.ndarray) -> float:
    """Yaw of a frame about the vertical: the direction of its x axis, or of its y axis + 90
    degrees when x is within 30 degrees of the vertical (a frame pointing along x)."""
    if np.hypot(*rotation[:2, 0]) >= 0.5:
        return float(np.arctan2(rotation[1, 0], rotation[0, 0]))
    return float(np.arctan2(rotation[1, 1], rotation[0, 1]) - np.pi / 2)


def object_frame(tcp_pose: np.ndarray) -> np.ndarray:
    """A gravity-aligned object frame at the TCP: its position, its heading about z.

    Real demos rarely record object poses; at a grasp or release the object sits at the TCP,
    and only its position and heading are meaningful (objects rest upright on the table).
    """
    frame = np.eye(4)
    frame[:3, :3] = rot_z(heading(tcp_pose[:3, :3]))
    frame[:3, 3] = tcp_pose[:3, 3]
    return frame


def planar_move(frame: np.ndarray, dx: float, dy: float, yaw: float) -> np.ndarray:
    """``frame`` shifted by (dx, dy) on the table and turned by ``yaw`` about its own z."""
    moved = frame.copy()
    moved[:3, :3] = rot_z(yaw) @ frame[:3, :3]
    moved[:3, 3] = frame[:3, 3] + (dx, dy, 0.0)
    return moved


def follow_object(tcp_poses: np.ndarray, object_src: np.ndarray, object_new: np.ndarray) -> np.ndarray:
    """T_new = T_obj_new · inv(T_obj_src) · T_eef_src for every pose of a segment."""
    return object_new @ np.linalg.inv(object_src) @ tcp_poses


def min_jerk(n: int) -> np.ndarray:
    """``n`` samples of the min-jerk profile from 0 to 1 (both ends included)."""
    tau = np.linspace(0.0, 1.0, n)
    return tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)


def quintic(x0: np.ndarray, v0: np.ndarray, a0: np.ndarray, x1: np.ndarray, v1: np.ndarray,
            a1: np.ndarray, duration: float, t: np.ndarray) -> np.ndarray:
    """(len(t), d) values at times ``t`` of the quintic that starts at ``x0`` with velocity
    ``v0`` and acceleration ``a0`` and ends ``duration`` later at ``x1``, ``v1``, ``a1``: the
    minimum-jerk motion between those boundary states."""
    T = duration
    d = x1 - x0
    c3 = (20 * d - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T ** 2) / (2 * T ** 3)
    c4 = (-30 * d + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T ** 2) / (2 * T ** 4)
    c5 = (12 * d - 6 * (v1 + v0) * T + (a1 - a0) * T ** 2) / (2 * T ** 5)
    t = np.asarray(t, dtype=np.float64)[:, None]
    return x0 + t * (v0 + t * (a0 / 2 + t * (c3 + t * (c4 + t * c5))))


def boundary_state(values: np.ndarray, fps: float, at_end: bool) -> tuple[np.ndarray, np.ndarray]:
    """(velocity, acceleration) at the first (or, ``at_end``, the last) of a few consecutive
    samples (k, d), from a least-squares quadratic: robust to sensor noise, exact on a
    parabola. One sample gives rest."""
    k = len(values)
    if k < 2:
        zero = np.zeros(values.shape[1])
        return zero, zero
    fit = _quadratic_fit(k, at_end) @ values   # rows: value, slope, curvature per frame
    if k == 2:
        return fit[1] * fps, np.zeros(values.shape[1])
    return fit[1] * fps, 2 * fit[2] * fps ** 2


@lru_cache(maxsize=64)
def _quadratic_fit(k: int, at_end: bool) -> np.ndarray:
    """The least-squares map from k samples to the coefficients of a polynomial (degree up to
    2) in frames, with frame 0 at the first sample (or the last, ``at_end``)."""
    t = np.arange(k) - (k - 1 if at_end else 0.0)
    degree = min(2, k - 1)
    return np.linalg.pinv(np.vander(t, degree + 1, increasing=True))


def interpolate(start: np.ndarray, end: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses from ``start`` to ``end`` at fractions ``s``: linear position, slerp rotation."""
    out = np.tile(np.eye(4), (len(s), 1, 1))
    out[:, :3, 3] = start[:3, 3] + s[:, None] * (end[:3, 3] - start[:3, 3])
    q0, q1 = matrix_to_quat(np.stack([start[:3, :3], end[:3, :3]]))
    out[:, :3, :3] = quat_to_matrix(slerp(q0, q1, s))
    return out


def tcp_path(embodiment, joints: np.ndarray, frame: str = "tcp") -> np.ndarray:
    """(T, 4, 4) TCP poses of a joint trajectory, through the embodiment's FK."""
    return np.asarray(embodiment.fk(np.asarray(joints, dtype=np.float64), frame=frame))
