"""The per-step trajectory features a backbone conditions on, from the embodiment's FK.

Three modes, each a list of columns (the backbone appends the in-window flag per window):

- ``opening``: end-effector pose (position, quaternion x y z w with w >= 0) and the gripper
  opening as a fraction of the maximum;
- ``finger_joints``: the same pose and the two finger joint positions, as the released
  AnchorDream RoboCasa checkpoint was trained (robosuite's ``robot0_base_to_eef_pos``,
  ``robot0_base_to_eef_quat`` and ``robot0_gripper_qpos``, per Jay-Ye/AnchorDream
  ``cosmos_predict2/data/traj_conditioned/traj_conditioned_dataset.py``);
- ``rotation_6d``: the position, the rotation's first two columns (r11 r21 r31, r12 r22 r32:
  the continuous 6D representation of Zhou et al., CVPR 2019) and the opening fraction.

Why a third: a quaternion is continuous nowhere near w = 0, and a top-down gripper lives there
(its rotation is about 180 degrees about a horizontal axis). ``w >= 0`` then flips x y z
between +-1 as w crosses zero: on the 199 expanded Lift trajectories of the 2026-12-23
validity run, half of all steps have qx < 0 and half qx > 0 (qx's spread 0.97, |w|'s median
0.011) for grippers that all point down. In the committed Lift model's embedder a flip moves a
token by 0.13 (the qx column's weights, norm 0.066, times 2), the cube's position (the end
effector's xy spread at the grasp, 5-6 cm) by 0.012: the tokens carry the sign far more than
where the cube is. The 6D columns of the same rotations are continuous.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import AnchorDreamError
from ..geometry import matrix_to_quat
from ..trajectory import Trajectory

#: the columns of each mode of :func:`trajectory_features`
FEATURE_MODES = {
    "opening": ("x", "y", "z", "qx", "qy", "qz", "qw", "gripper"),
    "finger_joints": ("x", "y", "z", "qx", "qy", "qz", "qw", "finger_1", "finger_2"),
    "rotation_6d": ("x", "y", "z", "r11", "r21", "r31", "r12", "r22", "r32", "gripper"),
}
#: the modes whose columns 3:7 are a quaternion (renormalised when resampled)
QUATERNION_MODES = ("opening", "finger_joints")
#: columns of the default mode
FEATURE_NAMES = FEATURE_MODES["opening"]


def trajectory_features(trajectory: Trajectory, embodiment: Any, frame: str = "tcp",
                        mode: str = "opening") -> np.ndarray:
    """(T, len(FEATURE_MODES[mode])) float32 per step: end-effector position (m, base frame),
    its rotation from ``embodiment.fk(q, frame)`` (quaternion x, y, z, w with w >= 0, or the
    matrix's first two columns in ``rotation_6d``), then the gripper: opening / max opening
    (``opening``, ``rotation_6d``) or ``embodiment.finger_positions(opening)``, two values
    (``finger_joints``)."""
    if mode not in FEATURE_MODES:
        raise AnchorDreamError(f"unknown trajectory feature mode {mode!r}; use one of {sorted(FEATURE_MODES)}")
    if list(getattr(embodiment, "joint_names", [])) and trajectory.joints.shape[1] != len(embodiment.joint_names):
        raise AnchorDreamError(
            f"trajectory {trajectory.id!r} has {trajectory.joints.shape[1]} joints but embodiment "
            f"{getattr(embodiment, 'name', '?')!r} has {len(embodiment.joint_names)}; use the trajectory's own embodiment")
    poses = np.stack([np.asarray(embodiment.fk(q, frame=frame), dtype=np.float64) for q in trajectory.joints])
    if mode == "rotation_6d":
        rotation = poses[:, :3, :2].transpose(0, 2, 1).reshape(len(poses), 6)   # r11 r21 r31 r12 r22 r32
    else:
        rotation = matrix_to_quat(poses[:, :3, :3])[:, [1, 2, 3, 0]]  # (x, y, z, w), w >= 0
    max_opening = float(getattr(embodiment, "max_opening", 0) or 0)
    if max_opening <= 0:
        raise AnchorDreamError(f"embodiment {getattr(embodiment, 'name', '?')!r} has no positive max_opening")
    opening = np.clip(trajectory.gripper, 0.0, max_opening)
    gripper = (_finger_joints(embodiment, opening) if mode == "finger_joints"
               else (opening / max_opening)[:, None])
    return np.concatenate([poses[:, :3, 3], rotation, gripper], axis=1).astype(np.float32)


def _finger_joints(embodiment: Any, opening: np.ndarray) -> np.ndarray:
    finger_positions = getattr(embodiment, "finger_positions", None)
    fingers = (np.stack([np.asarray(finger_positions(w), dtype=np.float64) for w in opening])
               if finger_positions is not None else np.zeros((len(opening), 0)))
    if fingers.shape[1] != 2:
        raise AnchorDreamError(
            f"trajectory features 'finger_joints' need two finger joints, but embodiment "
            f"{getattr(embodiment, 'name', '?')!r} gives {fingers.shape[1]}; use trajectory_features: opening")
    return fingers
