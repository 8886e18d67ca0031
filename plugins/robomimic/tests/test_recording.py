"""robomimic / RoboCasa HDF5 seeds in their own action space: OSC_POSE deltas, object poses,
upside-down camera images; written to LeRobot with the same actions."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

import anchordream
from anchordream.geometry import matrix_to_quat
from anchordream.recording import ee_deltas

POS_MAX, ROT_MAX = 0.05, 0.5     # robosuite's default OSC_POSE output_max
#: robosuite's controller does not land exactly on each goal; recorded inputs carry that error
TRACKING_NOISE = 0.01


def panda_demo(robot, rng, n: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Smooth joint motion about the home pose; the fingers close from ``grasp`` on."""
    t = np.linspace(0, 1, n)[:, None]
    q = np.asarray(robot.home) + 0.25 * np.sin(2 * np.pi * (0.5 * t + rng.uniform(0, 1, 7))) * rng.uniform(0.3, 1, 7)
    grasp = n // 2
    opening = np.where(np.arange(n) < grasp, 0.08, np.maximum(0.08 - 0.01 * (np.arange(n) - grasp + 1), 0.04))
    return q, opening, grasp


@pytest.fixture(scope="module")
def robomimic_file(tmp_path_factory) -> tuple[Path, list[np.ndarray], list[np.ndarray]]:
    """Two demos in robomimic's layout: obs (joints, two finger joints, eef pose with xyzw
    quaternions, a cube, an upside-down agentview camera), OSC_POSE actions, flattened states."""
    robot = anchordream.embodiment("panda")
    rng = np.random.default_rng(7)
    path = tmp_path_factory.mktemp("robomimic") / "lift.hdf5"
    actions_of, images_of = [], []
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps({"env_name": "Lift", "env_kwargs": {"controller_configs": {
            "type": "OSC_POSE", "output_max": [POS_MAX] * 3 + [ROT_MAX] * 3}}})
        for k, n in enumerate((40, 48)):
            q, opening, grasp = panda_demo(robot, rng, n)
            tcp = robot.fk(q, "tcp")
            dpos, drot = ee_deltas(tcp)
            command = np.where(np.arange(n) >= grasp - 1, 1.0, -1.0)   # the close command leads the fingers
            actions = np.concatenate([dpos / POS_MAX, drot / ROT_MAX], axis=1) + rng.normal(0, TRACKING_NOISE, (n, 6))
            actions = np.concatenate([np.clip(actions, -1, 1), command[:, None]], axis=1)
            actions[-1, :6] = 0.0
            quat = matrix_to_quat(tcp[:, :3, :3])[:, [1, 2, 3, 0]]   # robosuite: xyzw
            images = rng.integers(0, 255, (n, 12, 16, 3), dtype=np.uint8)
            demo = data.create_group(f"demo_{k}")
            obs = demo.create_group("obs")
            obs["robot0_joint_pos"] = q
            obs["robot0_gripper_qpos"] = np.stack([opening / 2, -opening / 2], axis=1)
            obs["robot0_eef_pos"], obs["robot0_eef_quat"] = tcp[:, :3, 3], quat
            obs["cube_pos"] = np.tile([0.5, 0.1 * k, 0.02], (n, 1))
            obs["cube_quat"] = np.tile([0.0, 0.0, np.sin(0.2), np.cos(0.2)], (n, 1))
            obs["agentview_image"] = images[:, ::-1]    # stored upside down, as robosuite renders
            demo["actions"] = actions
            demo["states"] = rng.normal(size=(n, 32))
            demo.attrs["num_samples"] = n
            actions_of.append(actions)
            images_of.append(images)
    return path, actions_of, images_of


def test_osc_pose_actions_recomputed_from_the_states_agree_with_the_recorded_ones(robomimic_file):
    from anchordream.stages.write import state_and_action

    path, recorded, _ = robomimic_file
    robot = anchordream.embodiment("panda")
    trajectories = anchordream.dataset_reader("robomimic").read(path)
    assert trajectories[0].recording.action_kind == "osc_pose"
    for t, actions in zip(trajectories, recorded):
        ours = state_and_action(t.replace(embodiment="panda"), robot)
        assert ours["action_names"] == ["dx", "dy", "dz", "drx", "dry", "drz", "gripper"]
        error = np.abs(ours["action"][:-1, :6] - actions[:-1, :6])
        # the controller's tracking error (sigma 0.01 of the unit input) bounds the difference
        assert error.max() < 5 * TRACKING_NOISE and np.sqrt((error ** 2).mean()) < 1.5 * TRACKING_NOISE, error.max()
        # the gripper command switches when the fingers start closing, one frame after it was given
        assert np.mean(ours["action"][:, 6] == actions[:, 6]) >= 1 - 1.5 / len(t)


def test_object_poses_become_key_states_and_images_come_upright(robomimic_file):
    path, _, images = robomimic_file
    reader = anchordream.dataset_reader("robomimic")
    t = reader.read(path, [1])[0]
    (key,) = t.key_states
    assert key.object == "cube" and key.frame == 0
    np.testing.assert_allclose(key.pose()[:3, 3], [0.5, 0.1, 0.02])
    np.testing.assert_allclose(key.pose()[:2, :2], [[np.cos(0.4), -np.sin(0.4)], [np.sin(0.4), np.cos(0.4)]],
                               atol=1e-12)
    (views,) = reader.read_videos(path, [1])
    np.testing.assert_array_equal(views["agentview"], images[1])
    (stored,) = anchordream.dataset_reader("robomimic", image_convention="opencv").read_videos(path, [1])
    np.testing.assert_array_equal(stored["agentview"], images[1][:, ::-1])


def test_robomimic_seeds_written_to_lerobot_keep_their_osc_actions(robomimic_file, tmp_path):
    pytest.importorskip("lerobot")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from anchordream.stages.write import robot_type, state_and_action

    path, recorded, _ = robomimic_file
    robot = anchordream.embodiment("panda")
    trajectories = [t.replace(embodiment="panda") for t in anchordream.dataset_reader("robomimic").read(path)]
    rng = np.random.default_rng(0)
    episodes = [{"videos": {"agentview": rng.integers(0, 255, (len(t), 32, 32, 3), dtype=np.uint8)},
                 "task": t.task, **state_and_action(t, robot)} for t in trajectories]
    out = anchordream.dataset_writer("lerobot").write(tmp_path / "lerobot", episodes, fps=20,
                                                      robot_type=robot_type(trajectories, robot))
    ds = LeRobotDataset("local/lerobot", root=out, video_backend="pyav")
    assert ds.meta.robot_type == "panda" and ds.meta.features["action"]["shape"] == (7,)
    action = np.asarray(ds.hf_dataset.with_format("numpy")["action"])[: len(trajectories[0])]
    assert np.abs(action[:-1, :6] - recorded[0][:-1, :6]).max() < 5 * TRACKING_NOISE
