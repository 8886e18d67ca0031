"""Scripted SO-101 pick-and-place demos, recorded the way LeRobot's ``so101_follower`` records.

Each demo: home -> above the cube -> down -> close -> lift -> above the target -> down ->
open -> up -> home, min-jerk between the waypoints, the joints from the embodiment's
trajectory IK (its default weights: the rotation a 5-joint arm cannot make is left free).
The grasp points the jaws down, leaning back toward the base by 0.5 rad, and turned by a
random twist: straight down, the wrist flex reaches its limit over half of this table area,
and higher than 9 cm everywhere (stitched transitions pass higher than the demos' hover).

The dataset holds what a LeRobot recording of the real arm holds: ``observation.state`` and
``action`` with the elements ``shoulder_pan.pos`` ... ``wrist_roll.pos`` in degrees and
``gripper.pos`` in 0 (closed) .. 100 (open), at 30 fps by default, robot_type ``so101_follower``: the
lerobot reader maps them back with the embodiment's ``recording:`` conventions.

    .venv/bin/python examples/so101/seed_demos.py OUT_DIR --episodes 4
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

import anchordream
from anchordream.errors import AnchorDreamError
from anchordream.expand.poses import interpolate, min_jerk
from anchordream.geometry import rot_z
from anchordream.plugins import get_manager

TASK = "pick up the cube and place it on the target"
FPS = 30
GRASP_Z, HOVER_Z = 0.015, 0.08   # TCP height at grasp / above the cube, metres
CUBE = 0.03                      # the jaws close to this opening on the cube
SPEED = 0.12                     # mean TCP speed, m/s
LEAN = 0.5                       # tool axis leaning back toward the base, radians
#: jaws down, opening along the base's x at heading 0 (the TCP's axes at the home pose, turned down)
DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def grasp_pose(xyz, heading: float) -> np.ndarray:
    c, s = math.cos(-LEAN), math.sin(-LEAN)
    T = np.eye(4)
    T[:3, :3] = rot_z(heading) @ np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]) @ DOWN
    T[:3, 3] = xyz
    return T


def demo(robot, rng: np.random.Generator, fps: float = FPS) -> tuple[np.ndarray, np.ndarray]:
    """(joints (T, 5) radians, gripper opening (T,) metres) of one demo."""
    cube = np.array([rng.uniform(0.19, 0.25), rng.uniform(-0.08, 0.08), GRASP_Z])
    target = np.array([rng.uniform(0.19, 0.25), -np.sign(cube[1]) * rng.uniform(0.04, 0.1), GRASP_Z])
    pick = lambda p: grasp_pose(p, math.atan2(cube[1], cube[0]) + twist)  # noqa: E731
    twist = rng.uniform(-0.3, 0.3)
    place = lambda p: grasp_pose(p, math.atan2(target[1], target[0]) + twist)  # noqa: E731
    up = np.array([0.0, 0.0, HOVER_Z - GRASP_Z])
    home, open_ = robot.fk(robot.home, "tcp"), robot.max_opening
    waypoints = [(home, open_), (pick(cube + up), open_), (pick(cube), open_), (pick(cube), CUBE),
                 (pick(cube + up), CUBE), (place(target + up), CUBE), (place(target), CUBE),
                 (place(target), open_), (place(target + up), open_), (home, open_)]
    poses, grip = [home[None]], [np.array([open_])]
    for (a, ga), (b, gb) in zip(waypoints, waypoints[1:]):
        seconds = max(np.linalg.norm(b[:3, 3] - a[:3, 3]) / SPEED, 0.5 if ga != gb else 0.2)
        s = min_jerk(math.ceil(seconds * fps) + 1)[1:]
        poses.append(interpolate(a, b, s))
        grip.append(ga + s * (gb - ga))
    result = robot.ik_trajectory(np.concatenate(poses), q_seed=robot.home, frame="tcp")
    if not result.success:
        raise AnchorDreamError(f"scripted SO-101 demo not reachable: {result.reason}")
    return result.q, np.concatenate(grip)


def make_seed_data(root: Path, episodes: int = 4, seed: int = 0, fps: int = FPS) -> Path:
    """Write ``episodes`` demos to the LeRobot v3 dataset at ``root`` (replaced); return it."""
    robot = anchordream.embodiment("so101")
    rec = robot.descriptor.recording
    names = [j.feature for j in rec.joints] + [rec.gripper.feature]
    lo, hi = rec.gripper.range

    def episodes_():
        rng = np.random.default_rng(seed)
        for _ in range(episodes):
            q, opening = demo(robot, rng, fps)
            # the recorder's units: the inverse of the descriptor's q_rad = sign * deg * pi/180 + offset
            joints = np.stack([m.from_rad(q[:, j]) for j, m in enumerate(rec.joints)], axis=1)
            state = np.concatenate([joints, (lo + opening / robot.max_opening * (hi - lo))[:, None]], axis=1)
            yield {"state": state, "action": np.concatenate([state[1:], state[-1:]]), "task": TASK,
                   "state_names": names, "action_names": names}

    writer = get_manager().create("dataset_writer", "lerobot", repo_id="local/so101-pick-place", overwrite=True)
    return writer.write(Path(root), episodes_(), fps, robot_type=rec.robot_type)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="dataset folder to (re)create")
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fps", type=int, default=FPS, help="LeRobot records the SO-101 at 30")
    args = parser.parse_args()
    print(f"wrote {args.episodes} demos to {make_seed_data(args.out, args.episodes, args.seed, args.fps)}")


if __name__ == "__main__":
    main()
