"""Scripted Panda pick-and-place demos written as robosuite / robomimic record them (HDF5).

Each ``data/demo_N`` holds what a robomimic ``demo.hdf5`` from robosuite's Lift-style tasks
holds: ``obs/robot0_joint_pos`` (7, rad), ``obs/robot0_gripper_qpos`` (the two finger joints),
``obs/robot0_eef_pos`` / ``robot0_eef_quat`` (xyzw), ``obs/cube_pos`` / ``cube_quat`` (the
object), and ``actions``: robosuite's default OSC_POSE input, the TCP's motion to the next step
divided by the controller's output limits (0.05 m, 0.5 rad) and the gripper command (-1 open,
+1 close). The motion is the toolkit's scripted pick-and-place (min-jerk between waypoints,
joints from the Panda's trajectory IK); the demos are 20 Hz, as robomimic's are.

    .venv/bin/python examples/panda/seed_demos.py OUT.hdf5 --episodes 3
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import anchordream
from anchordream.demo.seed_demos import TASK, scripted_demo
from anchordream.geometry import matrix_to_quat
from anchordream.recording import ee_deltas, gripper_command

FPS = 20.0
POS_MAX, ROT_MAX = 0.05, 0.5


def make_seed_data(path: Path, episodes: int = 3, seed: int = 0) -> Path:
    import h5py

    robot = anchordream.embodiment("panda")
    rng = np.random.default_rng(seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps({"env_name": "PickPlaceCube", "type": 1, "env_kwargs": {
            "robots": ["Panda"], "control_freq": FPS,
            "controller_configs": {"type": "OSC_POSE", "output_max": [POS_MAX] * 3 + [ROT_MAX] * 3}}})
        for k in range(episodes):
            joints, opening, scene = scripted_demo(robot, rng, FPS)
            tcp = robot.fk(joints, "tcp")
            dpos, drot = ee_deltas(tcp)
            actions = np.concatenate([np.clip(dpos / POS_MAX, -1, 1), np.clip(drot / ROT_MAX, -1, 1),
                                      gripper_command(opening)[:, None]], axis=1)
            demo = data.create_group(f"demo_{k}")
            demo.attrs["num_samples"] = len(joints)
            demo.attrs["ep_meta"] = json.dumps({"lang": TASK})
            obs = demo.create_group("obs")
            obs["robot0_joint_pos"] = joints
            obs["robot0_gripper_qpos"] = np.stack([opening / 2, -opening / 2], axis=1)
            obs["robot0_eef_pos"] = tcp[:, :3, 3]
            obs["robot0_eef_quat"] = matrix_to_quat(tcp[:, :3, :3])[:, [1, 2, 3, 0]]
            obs["cube_pos"] = np.tile(scene["cube"], (len(joints), 1))
            obs["cube_quat"] = np.tile([0.0, 0.0, 0.0, 1.0], (len(joints), 1))
            demo["actions"] = actions
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(make_seed_data(args.out, args.episodes, args.seed))


if __name__ == "__main__":
    main()
