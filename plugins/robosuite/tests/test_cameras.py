"""Our Panda robot-only render from robosuite's cameras covers robosuite's own robot pixels.

The joint states are drawn around the task's start pose (so the arm stays in view), set in
robosuite, and robosuite's element segmentation (mapped to robot0_* / gripper0_* bodies) is
compared with the mask of AnchorDream's MuJoCo render of the panda embodiment (pybullet's
URDF) from the same cameras, imported as CameraSpecs in the base frame. PickPlaceCan's base
sits elsewhere in its world than Lift's, so the base-frame conversion is tested twice.
"""

from __future__ import annotations

import numpy as np
import pytest

from anchordream_robosuite.record import DEFAULT_CAMERAS as CAMERAS

WIDTH, HEIGHT = 160, 120


def robosuite_views(task: str, n: int, seed: int = 0):
    """(joints, openings, {camera: masks}, camera specs) for ``n`` joint states of ``task``."""
    from anchordream_robosuite.cameras import camera_spec
    from anchordream_robosuite.masks import robot_mask
    from anchordream_robosuite.scene import make_env, observe, robot_state

    env = make_env(task, cameras=CAMERAS, width=WIDTH, height=HEIGHT, segmentation=True, seed=seed)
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
    specs = [camera_spec(env, c, WIDTH, HEIGHT) for c in CAMERAS]
    env.close()  # robosuite's GL context is not made current again once another one is
    return np.array(joints), np.array(openings), masks, specs


@pytest.mark.parametrize("task", ["Lift", "PickPlaceCan"])
def test_our_panda_render_matches_robosuites_robot_segmentation(task):
    import anchordream
    from anchordream_robosuite.masks import iou

    joints, openings, masks, specs = robosuite_views(task, 4)
    assert specs[1].attach_to == "panda_hand" and specs[0].attach_to is None
    with anchordream.renderer("mujoco", anchordream.embodiment("panda")) as renderer:
        ours = renderer.render(joints, specs, gripper=openings)
    for cam in CAMERAS:
        scores = [iou(theirs, mine) for theirs, mine in zip(masks[cam], ours[cam].mask)]
        assert all(m.sum() > 100 for m in masks[cam]), f"{cam}: the robot is out of view"
        assert min(scores) >= 0.9, f"{task} {cam}: mask IoU {np.round(scores, 3)}"


def test_camera_files_load_as_the_same_camera_specs(lift):
    from anchordream.camera import CameraSpec, resolve_cameras
    from anchordream.config.schema import CameraConfig

    out, _ = lift
    entries = [CameraConfig(name="agentview", calibration=out / "cameras" / "agentview.yaml"),
               CameraConfig(name="robot0_eye_in_hand", calibration=out / "cameras" / "robot0_eye_in_hand.yaml",
                            attach_to="panda_hand")]
    fixed, wrist = resolve_cameras(entries, [])
    assert isinstance(fixed, CameraSpec) and (fixed.width, fixed.height) == (64, 64)
    assert fixed.cx == pytest.approx(31.5) and wrist.attach_to == "panda_hand"
    # agentview looks back at the robot from in front of it, above the table
    assert fixed.pose[0, 3] > 0.5 and fixed.pose[0, 2] < 0 and fixed.pose[2, 2] < 0
