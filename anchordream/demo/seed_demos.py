"""Pick-and-place seed demos for PiPER and Panda, written as a local LeRobot v3 dataset.

Each demo picks a cube from a random spot on the table and places it on a random target:
home -> above the cube -> down -> close -> lift -> above the target -> down -> open -> up ->
home. Two styles:

- ``scripted``: min-jerk between waypoints, stopping at each (a robot program);
- ``teleop``: what a person teleoperating records: the motion keeps going through the
  waypoints above the cube and the target (a C2 spline, stopping only to grasp and release),
  lifts and lowers mostly vertically near the table, and the readings carry sensor noise
  and the occasional repeated (stale) frame. :func:`teleop_demo` also returns the clean
  motion, so tests can tell what the cleaning should give back.

Grasps are top-down with a random heading per demo and the joints come from the
embodiment's trajectory IK, so every frame is kinematically real. Features: ``observation.state`` (6 joints + gripper opening in metres),
``action`` (the next state) and, with ``image_size``, a small top-down ``observation.images.top``
sketch of the scene (cube, target, gripper). Written through the ``lerobot`` dataset_writer.

    python -m anchordream.demo.seed_demos OUT_DIR --episodes 10 [--style teleop --robot panda --fps 30]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from anchordream.errors import AnchorDreamError
from anchordream.plugins import get_manager
from anchordream.expand.poses import interpolate, min_jerk
from anchordream.geometry import rot_z

TASK = "pick up the cube and place it on the target"
GRASP_Z = 0.02      # TCP (fingertip) height at grasp and place, metres above the table
HOVER_Z = 0.12      # TCP height above the cube / target
LIFT_Z = 0.05       # teleop: lifted (and lowered) straight up to this height above the table
CUBE = 0.04         # cube width: the gripper closes to this opening
SPEED = 0.15        # mean TCP speed of a move, m/s
STYLES = ("scripted", "teleop")


@dataclass(frozen=True)
class Workspace:
    """Where one robot's demos put the cube and the target, and how it grasps from above."""

    cube_x: tuple[float, float]
    cube_y: tuple[float, float]
    target_y: tuple[float, float]     # |y| of the target, on the other side from the cube
    down: np.ndarray                  # top-down TCP orientation at heading 0
    tilt: float = 0.0                 # lean away from the base, radians


WORKSPACES = {
    # PiPER with joint 6 at zero: z down, x pointing at the base. The grasp leans 0.5 rad away
    # from the base: its wrist (joint 5 within +/-1.22) cannot point straight down above ~8 cm,
    # and leaning keeps the whole table area reachable
    "piper": Workspace((0.22, 0.32), (-0.12, 0.12), (0.06, 0.14),
                       np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]), 0.5),
    # Panda's TCP at its ready pose: z down, x forward
    "panda": Workspace((0.42, 0.58), (-0.15, 0.15), (0.08, 0.18),
                       np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])),
}


def workspace(emb) -> Workspace:
    if emb.name not in WORKSPACES:
        raise AnchorDreamError(f"seed demos are scripted for {', '.join(WORKSPACES)}, not {emb.name!r}")
    return WORKSPACES[emb.name]


def _pose(ws: Workspace, xyz, yaw: float) -> np.ndarray:
    T = np.eye(4)
    c, s = math.cos(-ws.tilt), math.sin(-ws.tilt)
    lean = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    T[:3, :3] = rot_z(yaw) @ lean @ ws.down
    T[:3, 3] = xyz
    return T


def _scene(ws: Workspace, rng: np.random.Generator) -> dict:
    cube = np.array([rng.uniform(*ws.cube_x), rng.uniform(*ws.cube_y), GRASP_Z])
    target = np.array([rng.uniform(*ws.cube_x), -np.sign(cube[1]) * rng.uniform(*ws.target_y), GRASP_Z])
    # grasp roughly facing the base (joint 6 near zero), with a random twist
    return {"cube": cube, "target": target,
            "yaw_pick": math.atan2(cube[1], cube[0]) + rng.uniform(-0.3, 0.3),
            "yaw_place": math.atan2(target[1], target[0]) + rng.uniform(-0.3, 0.3),
            "speed": SPEED * rng.uniform(0.8, 1.2)}


def _joints(emb, poses: np.ndarray) -> np.ndarray:
    result = emb.ik_trajectory(poses, q_seed=emb.home, frame="tcp")
    if not result.success:
        raise AnchorDreamError(f"scripted demo not reachable: {result.reason}")
    return result.q


def scripted_demo(emb, rng: np.random.Generator, fps: float) -> tuple[np.ndarray, np.ndarray, dict]:
    """(joints (T, n), gripper (T,), scene) of one pick-and-place demo, stopping at every waypoint."""
    ws = workspace(emb)
    scene = _scene(ws, rng)
    cube, target, speed = scene["cube"], scene["target"], scene["speed"]
    home = emb.fk(emb.home, frame="tcp")
    up = np.array([0.0, 0.0, HOVER_Z - GRASP_Z])
    pick = lambda xyz: _pose(ws, xyz, scene["yaw_pick"])    # noqa: E731
    place = lambda xyz: _pose(ws, xyz, scene["yaw_place"])  # noqa: E731
    # (pose, gripper opening at that waypoint, seconds to hold there)
    open_, closed = emb.max_opening, CUBE
    waypoints = [
        (home, open_, 0.3),
        (pick(cube + up), open_, 0.0),
        (pick(cube), open_, 0.0),
        (pick(cube), closed, 0.3),
        (pick(cube + up), closed, 0.0),
        (place(target + up), closed, 0.0),
        (place(target), closed, 0.0),
        (place(target), open_, 0.3),
        (place(target + up), open_, 0.0),
        (home, open_, 0.3),
    ]
    poses, grip = [home[None]], [np.array([open_])]
    for (a, ga, _), (b, gb, hold) in zip(waypoints, waypoints[1:]):
        dist = np.linalg.norm(b[:3, 3] - a[:3, 3])
        seconds = max(dist / speed, 0.4 if ga != gb else 0.0, 0.2)
        s = min_jerk(max(2, math.ceil(seconds * fps) + 1))[1:]
        poses.append(interpolate(a, b, s))
        grip.append(ga + s * (gb - ga))
        n_hold = int(round(hold * fps))
        poses.append(np.repeat(b[None], n_hold, axis=0))
        grip.append(np.full(n_hold, gb))
    poses, grip = np.concatenate(poses), np.concatenate(grip)
    return _joints(emb, poses), grip, scene


def _through(start: np.ndarray, vias: list[np.ndarray], end: np.ndarray, speed: float,
             fps: float) -> np.ndarray:
    """Poses from ``start`` through the via positions to ``end`` without stopping at the vias:
    a C2 cubic spline in position (at rest at both ends), rotation slerped along it."""
    from scipy.interpolate import CubicSpline

    points = np.array([start[:3, 3], *vias, end[:3, 3]])
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]) / speed
    spline = CubicSpline(knots, points, bc_type="clamped")
    t = np.arange(1, math.ceil(knots[-1] * fps) + 1) / fps
    t[-1] = knots[-1]
    poses = interpolate(start, end, min_jerk(len(t) + 1)[1:])
    poses[:, :3, 3] = spline(t)
    return poses


def teleop_demo(emb, rng: np.random.Generator, fps: float = 30.0, *, noise: float = 2e-4,
                repeat_rate: float = 0.01) -> tuple[np.ndarray, np.ndarray, dict]:
    """(joints, gripper, scene) of one teleoperated-like pick-and-place demo.

    The readings carry Gaussian noise (``noise`` rad on the joints, a tenth of it in metres on
    the gripper, so a reading can sit a hair past a limit) and each frame repeats the one
    before with probability ``repeat_rate`` (a stale sensor reading). ``scene["clean"]`` holds
    the ``(joints, gripper)`` before noise and repeats.
    """
    ws = workspace(emb)
    scene = _scene(ws, rng)
    cube, target, speed = scene["cube"], scene["target"], scene["speed"]
    home = emb.fk(emb.home, frame="tcp")
    grasp = _pose(ws, cube, scene["yaw_pick"])
    release = _pose(ws, target, scene["yaw_place"])
    hover, lift = np.array([0.0, 0.0, HOVER_Z - GRASP_Z]), np.array([0.0, 0.0, LIFT_Z - GRASP_Z])
    open_, closed = emb.max_opening, CUBE

    def hold(pose, g0, g1, seconds):  # the hand waits while the gripper moves
        s = min_jerk(math.ceil(seconds * fps) + 1)[1:]
        return np.repeat(pose[None], len(s), axis=0), g0 + s * (g1 - g0)

    moves = [
        _through(home, [cube + hover], grasp, speed, fps),
        hold(grasp, open_, closed, 0.5),
        _through(grasp, [cube + lift / 2, cube + lift, cube + hover, target + hover, target + lift,
                         target + lift / 2], release, speed, fps),
        hold(release, closed, open_, 0.5),
        _through(release, [target + lift / 2, target + lift, target + hover], home, speed, fps),
    ]
    poses, grip, opening = [home[None]], [np.array([open_])], open_
    for move in moves:
        if isinstance(move, tuple):
            poses.append(move[0])
            grip.append(move[1])
            opening = move[1][-1]
        else:
            poses.append(move)
            grip.append(np.full(len(move), opening))
    joints, grip = _joints(emb, np.concatenate(poses)), np.concatenate(grip)
    scene["clean"] = (joints.copy(), grip.copy())
    joints = joints + rng.normal(0.0, noise, joints.shape)
    grip = grip + rng.normal(0.0, noise / 10, grip.shape)
    for t in np.flatnonzero(rng.random(len(joints)) < repeat_rate):
        if t > 0:
            joints[t], grip[t] = joints[t - 1], grip[t - 1]
    return joints, grip, scene


def _sketch(size: int, scene: dict, cube_xy: np.ndarray, tcp_xy: np.ndarray, opening: float) -> np.ndarray:
    """A top-down sketch: table grey, target green, cube red (in the gripper once grasped)."""
    img = np.full((size, size, 3), 90, np.uint8)

    def square(xy, half, color):
        # x (away from the robot) goes up the image, y to the left; 0.5 m across
        r = int((0.45 - xy[0]) / 0.3 * size)
        c = int((0.25 - xy[1]) / 0.5 * size)
        img[max(r - half, 0):max(r + half, 0), max(c - half, 0):max(c + half, 0)] = color

    square(scene["target"], max(size // 12, 1), (40, 160, 60))
    square(cube_xy, max(size // 20, 1), (200, 40, 40))
    square(tcp_xy, max(size // 40, 1), (230, 230, 230) if opening > CUBE + 1e-3 else (30, 30, 30))
    return img


def _top_view(emb, joints: np.ndarray, grip: np.ndarray, scene: dict, size: int) -> np.ndarray:
    """(T, size, size, 3) sketches of a demo: the cube rides in the gripper while it is closed."""
    tcp = emb.fk(joints, frame="tcp")[:, :3, 3]
    held = np.flatnonzero(grip <= CUBE + 1e-6)
    frames = []
    for t in range(len(joints)):
        cube_xy = scene["cube"][:2] if t < held[0] else tcp[t, :2] if t <= held[-1] else scene["target"][:2]
        frames.append(_sketch(size, scene, cube_xy, tcp[t, :2], grip[t]))
    return np.stack(frames)


def make_seed_data(root: str | Path, episodes: int = 5, seed: int = 0, fps: int = 15,
                   image_size: int | None = None, task: str = TASK, overwrite: bool = True,
                   style: str = "scripted", robot: str = "piper") -> Path:
    """Write ``episodes`` demos of ``style`` (scripted or teleop) for ``robot`` (piper or
    panda) to the LeRobot v3 dataset at ``root``; return it."""
    if style not in STYLES:
        raise AnchorDreamError(f"unknown seed demo style {style!r}; use one of {', '.join(STYLES)}")
    root = Path(root)
    if image_size is not None and image_size < 32:
        raise AnchorDreamError(f"image_size {image_size} is too small for lerobot's video encoder; use 32 or more")
    if root.exists() and not overwrite:
        raise AnchorDreamError(f"{root} exists; remove it or pass overwrite=True")
    manager = get_manager()
    emb = manager.create("embodiment", robot)
    workspace(emb)
    demo = scripted_demo if style == "scripted" else teleop_demo
    names = [*emb.joint_names, "gripper"]

    def demos():
        rng = np.random.default_rng(seed)
        for _ in range(episodes):
            joints, grip, scene = demo(emb, rng, fps)
            state = np.concatenate([joints, grip[:, None]], axis=1)
            episode = {"state": state, "action": np.concatenate([state[1:], state[-1:]]), "task": task,
                       "state_names": names, "action_names": names}
            if image_size:
                episode["videos"] = {"top": _top_view(emb, joints, grip, scene, image_size)}
            yield episode

    writer = manager.create("dataset_writer", "lerobot", repo_id=f"local/{robot}-pick-place", overwrite=True)
    return writer.write(root, demos(), fps, robot_type=emb.name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="dataset folder to (re)create")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fps", type=int, default=15)
    parser.add_argument("--image-size", type=int, default=None, help="add a small top-down video")
    parser.add_argument("--style", choices=STYLES, default="scripted")
    parser.add_argument("--robot", choices=sorted(WORKSPACES), default="piper")
    args = parser.parse_args()
    path = make_seed_data(args.out, args.episodes, args.seed, args.fps, args.image_size,
                          style=args.style, robot=args.robot)
    print(f"wrote {args.episodes} demos to {path}")


if __name__ == "__main__":
    main()
