"""Rigid-body geometry of expansion: object frames, rigid moves, min-jerk, slerp, easing.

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


def eased_frames(n: int, fps: float, ramp_in: tuple[float, float] | None = None,
                 ramp_out: tuple[float, float] | None = None) -> np.ndarray | None:
    """Fractional frame indices (0 to n-1) at which to resample an ``n``-frame segment, one
    per 1/fps seconds, so that it starts at ``rate`` times its own speed and reaches it over
    ``seconds`` (``ramp_in = (rate, seconds)``), and slows likewise to a rate over its last
    ``ramp_out``: the same path, eased in or out. The rate follows a minimum-jerk profile
    (10u^3 - 15u^4 + 6u^5), so the segment's acceleration stays continuous; its peak
    adds (1 - rate) x 1.875 / seconds of the segment's speed to it, and its jerk
    (1 - rate) x 5.77 / seconds^2. The ramps are stretched a little so that the segment
    lasts a whole number of frames. None when the ramps do not fit in the segment."""
    (rate_in, d_in), (rate_out, d_out) = ramp_in or (1.0, 0.0), ramp_out or (1.0, 0.0)
    length = (n - 1) / fps
    extra = d_in * (1 - rate_in) / 2 + d_out * (1 - rate_out) / 2
    frames = max(n - 1, round((length + extra) * fps))
    if extra > 0:
        scale = (frames / fps - length) / extra
        d_in, d_out = d_in * scale, d_out * scale
    # seconds of the original segment each ramp covers
    cover_in, cover_out = d_in * (1 + rate_in) / 2, d_out * (1 + rate_out) / 2
    if n < 2 or cover_in + cover_out > length:
        return None
    t = np.arange(frames + 1) / fps
    total = frames / fps

    def ramp(u: np.ndarray, rate: float, seconds: float) -> np.ndarray:   # original seconds in u
        x = np.clip(u / seconds, 0.0, 1.0) if seconds > 0 else np.ones_like(u)
        return rate * u + (1 - rate) * seconds * x ** 4 * (2.5 - 3 * x + x ** 2)

    tau = t - d_in * (1 - rate_in) / 2
    head, tail = t < d_in, t > total - d_out
    tau[head] = ramp(t[head], rate_in, d_in)
    tau[tail] = length - ramp(total - t[tail], rate_out, d_out)
    return np.clip(tau * fps, 0.0, n - 1)


def resample(values: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """``values`` (n, ...) at fractional ``frames``, linearly between neighbours."""
    lo = np.minimum(np.floor(frames).astype(int), len(values) - 2)
    w = (frames - lo).reshape(-1, *([1] * (values.ndim - 1)))
    return values[lo] * (1 - w) + values[lo + 1] * w


def resample_poses(poses: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """(n, 4, 4) ``poses`` at fractional ``frames``: linear position, slerp rotation."""
    from scipy.spatial.transform import Rotation, Slerp

    out = np.tile(np.eye(4), (len(frames), 1, 1))
    out[:, :3, 3] = resample(poses[:, :3, 3], frames)
    out[:, :3, :3] = Slerp(np.arange(len(poses)), Rotation.from_matrix(poses[:, :3, :3]))(frames).as_matrix()
    return out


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
