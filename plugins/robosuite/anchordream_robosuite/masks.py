"""robosuite's own robot pixels, from its element segmentation.

``camera_segmentations="element"`` gives each pixel a geom id (-1: nothing); a geom is the
robot's when its body (``geom_bodyid``) is named ``robot0_*`` (the arm) or ``gripper0_*``
(the hand and fingers). robosuite's "robot" segmentation level returned other ids in our
runs, so the mapping is done here. The mount (``fixed_mount0_*``) is not the robot.

:func:`label_image` extends the mapping to the task's objects, for the replay's truth: 0
nothing, 1 the robot, 2.. one label per object, a geom being an object's when its body's
name starts with the object's robosuite name (``cube`` owns ``cube_main``).
"""

from __future__ import annotations

import numpy as np

ROBOT_PREFIXES = ("robot0_", "gripper0_")


def robot_geoms(env) -> np.ndarray:
    """Bool per geom id: drawn as part of the Panda."""
    model = env.sim.model._model
    names = [model.body(int(b)).name for b in model.geom_bodyid]
    return np.array([n.startswith(ROBOT_PREFIXES) for n in names], dtype=bool)


def object_body(body: str) -> str:
    """A robosuite object's name from its main body's (``cubeA_main`` -> ``cubeA``)."""
    return body.removesuffix("_main")


def geom_labels(env, objects) -> np.ndarray:
    """uint8 label per geom id: 1 the Panda's (:func:`robot_geoms`), 2 + i the i-th of
    ``objects`` (robosuite object names), 0 the rest."""
    model = env.sim.model._model
    names = [model.body(int(b)).name for b in model.geom_bodyid]
    labels = np.zeros(len(names), dtype=np.uint8)
    for i, obj in enumerate(objects):
        labels[[n == obj or n.startswith(f"{obj}_") for n in names]] = 2 + i
    labels[robot_geoms(env)] = 1
    return labels


def _per_pixel(obs: dict, camera: str, per_geom: np.ndarray, nothing) -> np.ndarray:
    seg = np.asarray(obs[f"{camera}_segmentation_element"])[..., -1].astype(np.int64)
    return np.where(seg >= 0, per_geom[np.clip(seg, 0, len(per_geom) - 1)], nothing)


def robot_mask(env, obs: dict, camera: str) -> np.ndarray:
    """(H, W) bool: robosuite's robot pixels in ``camera`` (images upright, OpenCV rows)."""
    return _per_pixel(obs, camera, robot_geoms(env), False)


def label_image(obs: dict, camera: str, labels: np.ndarray) -> np.ndarray:
    """(H, W) uint8: each pixel's label in ``camera`` from :func:`geom_labels`' ``labels``."""
    return _per_pixel(obs, camera, labels, 0).astype(np.uint8)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


def segmented_views(task: str, n: int, width: int, height: int, seed: int = 0):
    """(joints, openings, {camera: robosuite's robot masks}, camera specs) for ``n`` joint
    states of ``task`` drawn around its start pose (seeded), at ``width`` x ``height``."""
    from .cameras import camera_spec
    from .record import DEFAULT_CAMERAS as CAMERAS
    from .scene import make_env, observe, robot_state

    env = make_env(task, cameras=CAMERAS, width=width, height=height, segmentation=True, seed=seed)
    env.reset()
    robot = env.robots[0]
    start = env.sim.data.qpos[robot._ref_joint_pos_indexes].copy()
    rng = np.random.default_rng(seed)
    joints, openings, masks = [], [], {c: [] for c in CAMERAS}
    for k in range(n):
        # the shoulder leans forward (down towards the table), which keeps the hand in
        # agentview's frame; the other joints move either way
        q = start + (rng.uniform(-0.25, 0.25, 7) + (0, 0.3, 0, 0.2, 0, 0, 0) if k else 0.0)
        opening = 0.08 if k % 2 == 0 else 0.02
        env.sim.data.qpos[robot._ref_joint_pos_indexes] = q
        env.sim.data.qpos[robot._ref_gripper_joint_pos_indexes["right"]] = [opening / 2, -opening / 2]
        env.sim.forward()
        obs = observe(env)
        q_obs, g_obs = robot_state(obs)
        joints.append(q_obs)
        openings.append(g_obs)
        for c in CAMERAS:
            masks[c].append(robot_mask(env, obs, c))
    specs = [camera_spec(env, c, width, height) for c in CAMERAS]
    env.close()  # robosuite's GL context is not made current again once another one is
    return np.array(joints), np.array(openings), masks, specs
