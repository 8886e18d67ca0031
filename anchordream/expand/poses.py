"""Rigid-body geometry of expansion: object frames, rigid moves, min-jerk and slerp.

Poses are 4x4 homogeneous matrices in the robot base frame (metres), stacked as (N, 4, 4).
"""

from __future__ import annotations

import numpy as np


def rot_z(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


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


def matrix_to_quat(rotations: np.ndarray) -> np.ndarray:
    """(N, 3, 3) -> (N, 4) unit quaternions (w, x, y, z), w >= 0 (Shepperd's method)."""
    r = np.asarray(rotations).reshape(-1, 3, 3)
    q = np.empty((len(r), 4))
    tr = np.trace(r, axis1=1, axis2=2)
    cases = np.stack([tr, r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]], axis=1).argmax(axis=1)
    for i, (m, case) in enumerate(zip(r, cases)):
        if case == 0:
            s = 2 * np.sqrt(1 + tr[i])
            q[i] = (s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
        elif case == 1:
            s = 2 * np.sqrt(1 + m[0, 0] - m[1, 1] - m[2, 2])
            q[i] = ((m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
        elif case == 2:
            s = 2 * np.sqrt(1 + m[1, 1] - m[0, 0] - m[2, 2])
            q[i] = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s)
        else:
            s = 2 * np.sqrt(1 + m[2, 2] - m[0, 0] - m[1, 1])
            q[i] = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(np.asarray(q).reshape(-1, 4), 1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Quaternions along the shortest arc from ``q0`` to ``q1`` at fractions ``s``."""
    dot = float(np.dot(q0, q1))
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 0.9995:  # nearly equal: linear interpolation is exact to rounding
        q = q0[None] + s[:, None] * (q1 - q0)[None]
        return q / np.linalg.norm(q, axis=1, keepdims=True)
    theta = np.arccos(dot)
    return (np.sin((1 - s) * theta)[:, None] * q0 + np.sin(s * theta)[:, None] * q1) / np.sin(theta)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) of the rotation taking ``a`` to ``b`` (3x3 each)."""
    cos = (np.trace(a.T @ b) - 1) / 2
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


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
