"""robosuite's own robot pixels, from its element segmentation.

``camera_segmentations="element"`` gives each pixel a geom id (-1: nothing); a geom is the
robot's when its body (``geom_bodyid``) is named ``robot0_*`` (the arm) or ``gripper0_*``
(the hand and fingers). robosuite's "robot" segmentation level returned other ids in our
runs, so the mapping is done here. The mount (``fixed_mount0_*``) is not the robot.
"""

from __future__ import annotations

import numpy as np

ROBOT_PREFIXES = ("robot0_", "gripper0_")


def robot_geoms(env) -> np.ndarray:
    """Bool per geom id: drawn as part of the Panda."""
    model = env.sim.model._model
    names = [model.body(int(b)).name for b in model.geom_bodyid]
    return np.array([n.startswith(ROBOT_PREFIXES) for n in names], dtype=bool)


def robot_mask(env, obs: dict, camera: str) -> np.ndarray:
    """(H, W) bool: robosuite's robot pixels in ``camera`` (images upright, OpenCV rows)."""
    seg = np.asarray(obs[f"{camera}_segmentation_element"])[..., -1].astype(np.int64)
    geoms = robot_geoms(env)
    return np.where(seg >= 0, geoms[np.clip(seg, 0, len(geoms) - 1)], False)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0
