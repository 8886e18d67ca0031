"""How well OSC_POSE actions recomputed from recorded states match the ones robosuite was given.

Runs robosuite's Lift with the Panda and its default controller (OSC_POSE, output_max 0.05 m /
0.5 rad, input in the base frame), drives it with smooth random inputs, writes the rollout in
robomimic's HDF5 layout (obs/robot0_joint_pos, robot0_gripper_qpos, robot0_eef_pos/quat,
cube_pos/quat, actions), reads it back with the ``robomimic`` reader and recomputes the actions
from the joint states with our ``panda`` embodiment's FK (what the writer does for synthetic
trajectories). Prints, per pose axis, the error of the raw recomputation and of the
recomputation scaled by the least-squares gain (the controller reaches only part of each
commanded delta within one 20 Hz step), and the RMS difference between our FK's recomputation
and one from robosuite's own recorded eef site poses (the FK and TCP-frame part of the error).

    MUJOCO_GL=egl .venv/bin/python benchmarks/robomimic_osc.py [--episodes 3] [--steps 60]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

import anchordream
from anchordream.stages.write import state_and_action


def rollout(env, rng, steps: int) -> dict[str, np.ndarray]:
    obs = env.reset()
    knots = rng.uniform(-0.6, 0.6, (steps // 15 + 2, 6))
    s = np.linspace(0, len(knots) - 1, steps)
    pose = np.stack([np.interp(s, np.arange(len(knots)), knots[:, i]) for i in range(6)], axis=1)
    grip = np.where((np.arange(steps) // 20) % 2 == 1, 1.0, -1.0)
    keys = ["robot0_joint_pos", "robot0_gripper_qpos", "robot0_eef_pos", "robot0_eef_quat", "cube_pos", "cube_quat"]
    record = {k: [] for k in keys}
    actions = np.concatenate([pose, grip[:, None]], axis=1)
    for t in range(steps):
        for k in keys:
            record[k].append(np.asarray(obs[k]).copy())
        obs, *_ = env.step(actions[t])
    return {**{k: np.stack(v) for k, v in record.items()}, "actions": actions}


def site_actions(pos: np.ndarray, quat_xyzw: np.ndarray) -> np.ndarray:
    """OSC inputs from robosuite's own recorded eef site poses (no FK of ours involved)."""
    from anchordream.geometry import quat_to_matrix
    from anchordream.recording import ee_deltas

    T = np.tile(np.eye(4), (len(pos), 1, 1))
    T[:, :3, :3] = quat_to_matrix(np.asarray(quat_xyzw)[:, [3, 0, 1, 2]])
    T[:, :3, 3] = pos
    dpos, drot = ee_deltas(T)
    return np.concatenate([dpos / 0.05, drot / 0.5], axis=1)


def main() -> None:
    import robosuite

    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--steps", type=int, default=60)
    args = ap.parse_args()
    env = robosuite.make("Lift", robots="Panda", has_renderer=False, has_offscreen_renderer=False,
                         use_camera_obs=False, control_freq=20)
    rng = np.random.default_rng(0)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "lift.hdf5"
        with h5py.File(path, "w") as f:
            data = f.create_group("data")
            data.attrs["env_args"] = json.dumps({"env_name": "Lift"})
            for k in range(args.episodes):
                demo = data.create_group(f"demo_{k}")
                for key, values in rollout(env, rng, args.steps).items():
                    demo.create_dataset(key if key == "actions" else f"obs/{key}", data=values)
        rollout_s = time.perf_counter() - started
        robot = anchordream.embodiment("panda")
        reader = anchordream.dataset_reader("robomimic")
        ours, theirs, site = [], [], []
        with h5py.File(path) as f:
            for t, recorded in zip(reader.read(path), reader.read_actions(path)):
                ours.append(state_and_action(t, robot)["action"][:-1])
                theirs.append(recorded[:-1])
                obs = f["data"][t.id]["obs"]
                site.append(site_actions(obs["robot0_eef_pos"][()], obs["robot0_eef_quat"][()])[:-1])
    ours, theirs, site = np.concatenate(ours), np.concatenate(theirs), np.concatenate(site)
    fk_rms = np.sqrt(((ours[:, :6] - site) ** 2).mean(axis=0))
    axes = ["dx", "dy", "dz", "drx", "dry", "drz"]
    gain = (ours[:, :6] * theirs[:, :6]).sum(0) / (ours[:, :6] ** 2).sum(0)
    raw = ours[:, :6] - theirs[:, :6]
    scaled = ours[:, :6] * gain - theirs[:, :6]
    print(f"robosuite {robosuite.__version__}: {args.episodes} rollouts x {args.steps} steps ({rollout_s:.1f} s); "
          f"inputs in units of output_max (|input| <= 1)")
    print(f"{'axis':5} {'gain':>6} {'rms raw':>8} {'rms scaled':>10} {'max scaled':>10} {'rms vs eef site':>15}")
    for i, a in enumerate(axes):
        print(f"{a:5} {gain[i]:6.3f} {np.sqrt((raw[:, i] ** 2).mean()):8.4f} "
              f"{np.sqrt((scaled[:, i] ** 2).mean()):10.4f} {np.abs(scaled[:, i]).max():10.4f} {fk_rms[i]:15.4f}")
    print(f"gripper command agreement: {np.mean(ours[:, 6] == theirs[:, 6]):.3f}")


if __name__ == "__main__":
    main()
