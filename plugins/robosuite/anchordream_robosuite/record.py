"""Record scripted seed demonstrations of a robosuite task.

``python -m anchordream_robosuite.record Lift out/lift --episodes 10`` (or
``anchordream-robosuite-record``) runs the scripted policy on seeds 0, 1, ... and keeps the
demos that succeed, writing into the output folder:

- ``<task>.hdf5``: robomimic's layout: ``data`` with ``env_args`` (JSON) and ``total``;
  ``data/demo_<i>`` with ``obs/<key>`` (robosuite's observations: ``robot0_joint_pos``,
  ``robot0_gripper_qpos`` (two finger joints), ``robot0_eef_pos``, object poses, camera
  images ``<camera>_image``), ``actions`` (OSC: delta position, delta rotation, gripper),
  ``states`` (MuJoCo's flattened state), ``rewards``, ``dones``, and attributes
  ``num_samples``, ``model_file`` and ``seed`` (the episode's random seed);
- ``lerobot/``: the same demos as a LeRobot v3 dataset (``observation.state`` = 7 joints +
  gripper opening in metres, ``action``, ``observation.images.<camera>`` videos), written by
  the ``lerobot`` dataset writer;
- ``cameras/<camera>.yaml``: each camera as a calibration file in the robot base frame (see
  :mod:`anchordream_robosuite.cameras`), for a manifest's ``cameras`` entries;
- ``record.json``: attempts, successes and the success rate.

``--placement-range 0.1`` places the objects within +-10 cm of the table centre (robosuite's
``UniformRandomSampler``; Lift's own range is +-3 cm), so that seeds span the positions an
expansion of +-10 cm asks for. ``--every 4`` keeps every 4th control step in the LeRobot
dataset (5 fps at robosuite's 20 Hz control): a video model then sees a whole pick in a short
window. Its ``action`` is then the OSC command summed over the 4 steps (the position and rotation
deltas, to first order; the gripper command of the last). The HDF5 file keeps every step.

Images are stored upright (rows top-down), not in robosuite's default OpenGL order.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from anchordream.errors import AnchorDreamError

from .encoding import HELP, lerobot_writer, video_encoding
from .scene import CONTROL_FREQ, make_env, robot_state, seed_scene, task_spec

DEFAULT_CAMERAS = ("agentview", "robot0_eye_in_hand")
MAX_STEPS = 500
SETTLE_STEPS = 10
OPEN_STEPS = 12


def run_episode(env, task: str, seed: int, cameras=()) -> dict:
    """One scripted episode from ``env.reset()`` in the scene of ``seed`` (:func:`.scene.seed_scene`:
    robosuite's own generators seeded, so a seed names one scene). Returns its arrays and whether
    it succeeded."""
    from .scripted import ScriptedPolicy

    seed_scene(env, seed)
    env.reset()
    # robosuite resets the fingers half open; open them first, unrecorded, so that the demo's
    # only gripper events are its grasps and releases (the segment operator's key states)
    for _ in range(OPEN_STEPS):
        obs, _, _, _ = env.step(np.r_[np.zeros(env.action_dim - 1), -1.0])
    policy = ScriptedPolicy(env, task, np.random.default_rng(seed))
    steps: list[dict] = []
    settle = 0
    while len(steps) < MAX_STEPS:
        action = policy(obs)
        state = env.sim.get_state().flatten()
        steps.append({"obs": obs, "action": action, "state": state})
        obs, reward, _, _ = env.step(action)
        steps[-1]["reward"] = float(reward)
        if policy.done:
            settle += 1
            if settle > SETTLE_STEPS:
                break
    success = bool(env._check_success())
    return {"steps": steps, "success": success, "seed": seed, "cameras": list(cameras)}


def _obs_arrays(steps: list[dict]) -> dict[str, np.ndarray]:
    keys = [k for k, v in steps[0]["obs"].items() if np.asarray(v).size]
    return {k: np.stack([np.asarray(s["obs"][k]) for s in steps]) for k in keys}


def env_args(task: str, cameras, width: int, height: int) -> dict:
    """robomimic's ``env_args``: what to build the environment again with."""
    from .scene import controller_config

    return {"env_name": task_spec(task).env_name, "type": 1, "env_version": _robosuite_version(),
            "env_kwargs": {"robots": ["Panda"], "controller_configs": controller_config("osc"),
                           "control_freq": CONTROL_FREQ, "camera_names": list(cameras),
                           "camera_heights": height, "camera_widths": width,
                           "has_renderer": False, "has_offscreen_renderer": bool(cameras),
                           "use_camera_obs": bool(cameras), "reward_shaping": False,
                           "ignore_done": True}}


def _robosuite_version() -> str:
    import robosuite

    return robosuite.__version__


def write_robomimic(path: Path, episodes: list[dict], args: dict, model_xml: str) -> None:
    import h5py

    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        total = 0
        for i, ep in enumerate(episodes):
            steps = ep["steps"]
            demo = data.create_group(f"demo_{i}")
            obs = demo.create_group("obs")
            for key, values in _obs_arrays(steps).items():
                obs.create_dataset(key, data=values, compression="gzip" if values.dtype == np.uint8 else None)
            demo.create_dataset("actions", data=np.stack([s["action"] for s in steps]))
            demo.create_dataset("states", data=np.stack([s["state"] for s in steps]))
            demo.create_dataset("rewards", data=np.array([s["reward"] for s in steps]))
            dones = np.zeros(len(steps), dtype=np.int64)
            dones[-1] = 1
            demo.create_dataset("dones", data=dones)
            demo.attrs["num_samples"] = len(steps)
            demo.attrs["model_file"] = model_xml
            demo.attrs["seed"] = ep["seed"]
            total += len(steps)
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps(args)
    tmp.replace(path)


def strided_actions(actions: np.ndarray, every: int) -> np.ndarray:
    """OSC actions (T, 7) over runs of ``every`` steps: deltas summed, the last gripper command."""
    if every == 1:
        return actions
    out = []
    for start in range(0, len(actions), every):
        run = actions[start:start + every]
        out.append(np.r_[run[:, :6].sum(0), run[-1, 6]])
    return np.stack(out)


def lerobot_episodes(episodes: list[dict], task: str, every: int = 1) -> list[dict]:
    out = []
    for ep in episodes:
        steps = ep["steps"][::every]
        state = np.stack([np.r_[robot_state(s["obs"])[0], robot_state(s["obs"])[1]] for s in steps])
        actions = strided_actions(np.stack([s["action"] for s in ep["steps"]]), every)
        out.append({
            "videos": {cam: np.stack([s["obs"][f"{cam}_image"] for s in steps]) for cam in ep["cameras"]},
            "state": state.astype(np.float32), "action": actions.astype(np.float32),
            "task": task_spec(task).text,
            "state_names": [f"panda_joint{i}" for i in range(1, 8)] + ["gripper_opening"],
            "action_names": ["dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"],
        })
    return out


def record(task: str, out: str | Path, *, episodes: int = 10, seed: int = 0, cameras=DEFAULT_CAMERAS,
           width: int = 128, height: int = 128, lerobot: bool = True, max_attempts: int | None = None,
           placement_range: float | None = None, every: int = 1, video: dict | None = None, log=print) -> dict:
    """Record ``episodes`` successful scripted demos of ``task`` into ``out``; returns the summary.
    ``placement_range``: the objects' placement half range (metres; None: the task's own);
    ``every``: the LeRobot dataset keeps every ``every``-th control step; ``video``: its encoding
    (the lerobot writer's ``video`` parameter; None: LeRobot's default)."""
    from .cameras import write_calibrations

    task_spec(task)
    if every < 1 or CONTROL_FREQ % every:
        raise AnchorDreamError(f"--every {every} must divide the {CONTROL_FREQ} Hz control rate "
                               "(a LeRobot dataset needs a whole fps): use 1, 2, 4, 5, 10 or 20")
    cameras = list(cameras)
    if lerobot and not cameras:
        raise AnchorDreamError("a LeRobot dataset needs camera videos; name --cameras or pass --no-lerobot")
    writer = lerobot_writer(True, video) if lerobot else None   # its video parameter checked before recording
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = make_env(task, cameras=cameras, width=width, height=height, placement_range=placement_range)
    kept, attempts = [], []
    limit = max_attempts if max_attempts is not None else 2 * episodes
    s = seed
    while len(kept) < episodes and len(attempts) < limit:
        ep = run_episode(env, task, s, cameras)
        attempts.append({"seed": s, "success": ep["success"], "steps": len(ep["steps"])})
        log(f"{task} seed {s}: {'success' if ep['success'] else 'failure'} ({len(ep['steps'])} steps)")
        if ep["success"]:
            kept.append(ep)
        s += 1
    if not kept:
        raise AnchorDreamError(f"the scripted policy failed all {len(attempts)} {task} attempts; nothing recorded")
    hdf5 = out / f"{task}.hdf5"
    args = env_args(task, cameras, width, height)
    if placement_range is not None:
        args["placement_range"] = placement_range   # not an env kwarg: the sampler is an object
    write_robomimic(hdf5, kept, args, env.sim.model.get_xml())
    written = {"robomimic": str(hdf5)}
    if cameras:
        write_calibrations(env, cameras, width, height, out / "cameras")
        written["cameras"] = str(out / "cameras")
    if lerobot:
        writer.write(out / "lerobot", lerobot_episodes(kept, task, every), CONTROL_FREQ // every,
                     robot_type="panda")
        written["lerobot"] = str(out / "lerobot")
    env.close()
    successes = sum(a["success"] for a in attempts)
    summary = {"task": task, "attempts": attempts, "recorded": len(kept), "placement_range": placement_range,
               "fps": CONTROL_FREQ // every, "video": video if lerobot else None,
               "success_rate": successes / len(attempts), "outputs": written}
    (out / "record.json").write_text(json.dumps(summary, indent=2))
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m anchordream_robosuite.record",
                                     description="Record scripted seed demos of a robosuite task.")
    parser.add_argument("task", help="Lift, Stack or PickPlaceCan")
    parser.add_argument("out", help="output folder")
    parser.add_argument("--episodes", type=int, default=10, help="successful demos to keep")
    parser.add_argument("--seed", type=int, default=0, help="first episode seed")
    parser.add_argument("--cameras", nargs="*", default=list(DEFAULT_CAMERAS))
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--height", type=int, default=128)
    parser.add_argument("--no-lerobot", action="store_true", help="write the robomimic HDF5 file only")
    parser.add_argument("--placement-range", type=float, default=None,
                        help="place the objects within +-this many metres of the table centre (Lift's own: 0.03)")
    parser.add_argument("--every", type=int, default=1,
                        help="keep every N-th control step in the LeRobot dataset (4: 5 fps)")
    parser.add_argument("--video", type=video_encoding, default=None, metavar="CODEC[:PIX_FMT[:CRF]]", help=HELP)
    args = parser.parse_args(argv)
    try:
        summary = record(args.task, args.out, episodes=args.episodes, seed=args.seed, cameras=args.cameras,
                         width=args.width, height=args.height, lerobot=not args.no_lerobot,
                         placement_range=args.placement_range, every=args.every, video=args.video)
    except AnchorDreamError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{summary['task']}: {summary['recorded']} demos recorded, scripted success rate "
          f"{summary['success_rate']:.0%} over {len(summary['attempts'])} seeds -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
