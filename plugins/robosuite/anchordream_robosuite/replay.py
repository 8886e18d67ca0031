"""The truth of new trajectories: each replayed in its robosuite task, its cameras recorded.

``anchordream-robosuite-replay Lift seeds/lift runs/lift truth/lift`` replays the accepted
trajectories of an AnchorDream run (``<run>/trajectories/``, their segmented seeds from
``<run>/expand/seeds/``) as :class:`~.evaluate.Evaluator` scores them (the seed's first
state, objects moved with their key states, joint position control at 20 Hz; each target led
by the controller's lag, so the robot is where the trajectory says), and observes the scene
frame for frame with the trajectory: frame k (time k / fps) is the observation after
control step round(k * 20 / fps), frame 0 the scene once its objects are placed. What a
renderer and a video model make of a trajectory can then be held against what the simulator
shows. Into the output folder, written beside it and renamed into place once whole:

- ``lerobot/``: a LeRobot v3 dataset (the ``lerobot`` dataset writer), one episode per
  trajectory: ``observation.images.<camera>`` the truth videos, ``observation.state`` the 7
  joints and the gripper opening (metres) the sim reached at those frames, ``action`` the
  trajectory's own joints and opening one frame ahead (the target the replay steered to; the
  last frame's repeated);
- ``truth/episode_<index>.safetensors``: per episode robosuite's segmentation ``labels.<camera>``
  (T, H, W) uint8 (0 nothing, 1 the robot, 2.. the task's objects, see :mod:`.masks`),
  ``position.<object>`` (T, 3) float64 each key-state object's true position (base frame,
  metres) and ``success`` (T,) uint8, the task's own check at each frame;
- ``cameras/<camera>.yaml``: the cameras' calibrations (:func:`~.cameras.write_calibrations`),
  to project base-frame points into the truth's images;
- ``index.json``: task, fps, cameras and their sizes, the labels, and per episode its
  trajectory ``id``, ``seed_id`` (and ``seed_demo``, the seed file's demo it names), ``length``
  (frames), the objects' offsets (``moved``, metres) and the replay's ``success`` (the
  evaluator's verdict, the settle time after the last frame included).

:func:`read_truth` reads it all back, one camera's videos decoded, per episode.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np

from anchordream import atomic
from anchordream.errors import AnchorDreamError
from anchordream.trajectory import Trajectory, load_trajectories

from .encoding import HELP, lerobot_writer, video_encoding
from .evaluate import CONTROLLER_LAG_S, Evaluator
from .masks import geom_labels, label_image, object_body
from .scene import CONTROL_FREQ, object_poses, observe, robot_state, task_spec

STATE_NAMES = [f"panda_joint{i}" for i in range(1, 8)] + ["gripper_opening"]
INDEX = "index.json"


def frame_steps(traj: Trajectory) -> list[int]:
    """The control step each frame of ``traj`` is observed at."""
    return [int(round(k * CONTROL_FREQ / traj.fps)) for k in range(len(traj))]


def _fps(trajectories: Sequence[Trajectory]) -> int:
    rates = sorted({float(t.fps) for t in trajectories})
    if len(rates) != 1 or rates[0] != int(rates[0]):
        raise AnchorDreamError(f"the trajectories run at {', '.join(map(str, rates))} fps; one LeRobot dataset "
                               "needs one whole fps (replay each rate into its own output)")
    return int(rates[0])


def _camera_observables(env, cameras: Sequence[str]) -> list[str]:
    return sorted(n for n in env.observation_names if n.startswith(tuple(f"{c}_" for c in cameras)))


def _return_freed_memory() -> None:
    """Hand the heap's free pages back to the system (glibc's ``malloc_trim``; elsewhere nothing).
    Each episode's hard reset frees the old sim's GL context (about 250 MB with Mesa's EGL,
    :mod:`.gl_context`) and the next builds one; glibc keeps what was freed, fragmented by the
    writer's allocations in between, and the replay's RSS climbed some 600 MB over its first
    episodes before levelling (1.7 GB in use, 2.6 GB resident): trimmed, it stays at what is used."""
    import ctypes

    try:
        trim = ctypes.CDLL(None).malloc_trim   # the process's own symbols: libc's
    except (OSError, AttributeError):          # not glibc
        return
    trim(0)


def _draw(env, observables: Sequence[str], on: bool) -> None:
    """robosuite draws its camera observables at every control step; the replay turns them on
    only at the steps it observes (half the drawing at 20 fps, and none while settling)."""
    for name in observables:
        env.modify_observable(name, "enabled", on)


class _Recorder:
    """The ``observe`` callback of one replay: each frame's images, labels, sim state, object
    positions and success, at the frames whose step it is."""

    def __init__(self, evaluator: Evaluator, traj: Trajectory, cameras: Sequence[str], objects: Sequence[str],
                 drawn: Sequence[str]):
        self.evaluator, self.cameras, self.objects, self.drawn = evaluator, list(cameras), list(objects), drawn
        self.frames_at: dict[int, list[int]] = {}
        for k, step in enumerate(frame_steps(traj)):
            self.frames_at.setdefault(step, []).append(k)
        self.labels = None
        self.rows: list[dict] = []

    def __call__(self, step: int) -> None:
        env, task = self.evaluator.env, self.evaluator.task
        if self.labels is None:   # the reset rebuilt the model: map its geoms now
            self.labels = geom_labels(env, self.objects)
        _draw(env, self.drawn, True)
        obs = observe(env)
        _draw(env, self.drawn, False)
        joints, opening = robot_state(obs)
        row = {"images": {c: np.asarray(obs[f"{c}_image"]) for c in self.cameras},
               "labels": {c: label_image(obs, c, self.labels) for c in self.cameras},
               "state": np.r_[joints, opening],
               "positions": {k: T[:3, 3].copy() for k, T in object_poses(env, task).items()},
               "success": bool(env._check_success())}
        self.rows.extend(row for _ in self.frames_at[step])


def _episode(traj: Trajectory, rows: list[dict], cameras: Sequence[str], text: str) -> dict:
    target = np.c_[traj.joints, traj.gripper]
    return {"videos": {c: np.stack([r["images"][c] for r in rows]) for c in cameras},
            "state": np.stack([r["state"] for r in rows]).astype(np.float32),
            "action": np.r_[target[1:], target[-1:]].astype(np.float32),
            "task": text, "state_names": STATE_NAMES, "action_names": STATE_NAMES,
            "provenance": {"trajectory": traj.id, "seed_id": traj.provenance.get("seed_id", traj.id)}}


def _save_truth(path: Path, rows: list[dict], cameras: Sequence[str], trajectory: str) -> None:
    from safetensors.numpy import save_file

    tensors = {f"labels.{c}": np.stack([r["labels"][c] for r in rows]) for c in cameras}
    tensors.update({f"position.{k}": np.stack([r["positions"][k] for r in rows]) for k in rows[0]["positions"]})
    tensors["success"] = np.array([r["success"] for r in rows], dtype=np.uint8)
    save_file(tensors, str(path), metadata={"trajectory": trajectory})


def replay(task: str, seed_file: str | Path, trajectories: Sequence[Trajectory],
           seeds: Mapping[str, Trajectory] | None, out: str | Path, cameras: Sequence[str] = ("agentview",),
           width: int = 96, height: int = 96, overwrite: bool = False, video: dict | None = None,
           log=print) -> dict:
    """Replay ``trajectories`` of ``task`` (``seeds``: their segmented seeds by id) from the
    recorded ``seed_file`` and write their truth into ``out``; returns the index; ``video``: the
    encoding of its LeRobot videos (the lerobot writer's ``video`` parameter; None: LeRobot's)."""
    from .cameras import write_calibrations

    spec = task_spec(task)
    out = Path(out)
    if out.exists() and not overwrite:
        raise AnchorDreamError(f"output {out} already exists; remove it or pass --overwrite")
    if not trajectories:
        raise AnchorDreamError("no trajectories to replay")
    cameras = list(cameras)
    if not cameras:
        raise AnchorDreamError("a truth video needs a camera; name one with --cameras")
    fps = _fps(trajectories)
    objects = {key: object_body(body) for key, body in spec.objects.items()}
    writer = lerobot_writer(overwrite, video)   # its video parameter checked before the simulator starts
    try:
        evaluator = Evaluator(task, seed_file, cameras=cameras, width=width, height=height, segmentation=True,
                              lead=CONTROLLER_LAG_S)
    except ValueError as exc:   # robosuite's word for a camera its scene lacks
        raise AnchorDreamError(f"{task} cannot draw cameras {', '.join(cameras)}: {exc}") from None
    try:
        for traj in trajectories:   # every bad input is found before the first replay
            evaluator.seed_demo(traj)
        drawn = _camera_observables(evaluator.env, cameras)
        _draw(evaluator.env, drawn, False)
        entries: list[dict] = []
        with atomic.staging_dir(out) as stage:
            (stage / "truth").mkdir(parents=True)

            def episodes() -> Iterator[dict]:
                for i, traj in enumerate(trajectories):
                    seed_id = traj.provenance.get("seed_id", traj.id)
                    recorder = _Recorder(evaluator, traj, cameras, list(objects.values()), drawn)
                    outcome = evaluator.run(traj, (seeds or {}).get(seed_id), observe=recorder,
                                            at=list(recorder.frames_at))
                    _return_freed_memory()
                    _save_truth(stage / "truth" / f"episode_{i:06d}.safetensors", recorder.rows, cameras, traj.id)
                    entries.append({"episode_index": i, "id": traj.id, "seed_id": seed_id,
                                    "seed_demo": evaluator.seed_demo(traj), "length": len(traj),
                                    "moved": outcome.moved, "success": outcome.success})
                    log(f"{traj.id}: {len(traj)} frames, {'success' if outcome.success else 'failure'}")
                    yield _episode(traj, recorder.rows, cameras, spec.text)

            writer.write(stage / "lerobot", episodes(), fps, robot_type="panda")
            write_calibrations(evaluator.env, cameras, width, height, stage / "cameras")
            index = {"task": task, "seed_file": str(seed_file), "fps": fps,
                     "cameras": {c: {"width": width, "height": height} for c in cameras},
                     "labels": {"nothing": 0, "robot": 1, **{k: 2 + i for i, k in enumerate(objects)}},
                     "objects": objects, "video": video, "episodes": entries}
            atomic.write_json(stage / INDEX, index)
    finally:
        evaluator.close()
    return index


def per_seed(trajectories: Sequence[Trajectory], count: int | None) -> list[Trajectory]:
    """The first ``count`` trajectories of each seed (all when None), in the given order."""
    if count is None:
        return list(trajectories)
    if count < 1:
        raise AnchorDreamError(f"--per-seed {count} must be at least 1")
    taken: dict[str, int] = {}
    kept = []
    for traj in trajectories:
        seed = traj.provenance.get("seed_id", traj.id)
        if taken.get(seed, 0) < count:
            taken[seed] = taken.get(seed, 0) + 1
            kept.append(traj)
    return kept


def read_truth(folder: str | Path, camera: str | None = None) -> list[dict]:
    """Per episode of a replay's output: its index entry, ``frames`` (T, H, W, 3) the truth video
    of ``camera`` (default: the first replayed), ``labels`` (T, H, W) its segmentation,
    ``positions`` {object: (T, 3)}, ``frame_success`` (T,) bool, and for the task's first
    grasped object (``object0``: Lift's cube) ``cube_label`` and ``cube_positions``."""
    from safetensors.numpy import load_file

    from anchordream.plugins import get_manager

    folder = Path(folder)
    if not (folder / INDEX).is_file():
        raise AnchorDreamError(f"{folder} holds no replay (no {INDEX}); write one with anchordream-robosuite-replay")
    index = json.loads((folder / INDEX).read_text())
    camera = camera or next(iter(index["cameras"]))
    if camera not in index["cameras"]:
        raise AnchorDreamError(f"camera {camera!r} was not replayed into {folder}; "
                               f"it has {', '.join(index['cameras'])}")
    reader = get_manager().create("dataset_reader", "lerobot", cameras={camera: f"observation.images.{camera}"})
    videos = reader.read_videos(folder / "lerobot", [e["episode_index"] for e in index["episodes"]], [camera])
    out = []
    for entry, video in zip(index["episodes"], videos):
        arrays = load_file(str(folder / "truth" / f"episode_{entry['episode_index']:06d}.safetensors"))
        positions = {k: arrays[f"position.{k}"] for k in index["objects"]}
        out.append({**entry, "frames": video[camera], "labels": arrays[f"labels.{camera}"], "positions": positions,
                    "frame_success": arrays["success"].astype(bool), "cube_label": index["labels"]["object0"],
                    "cube_positions": positions["object0"]})
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="anchordream-robosuite-replay",
                                     description="Replay an AnchorDream run's trajectories in their robosuite "
                                                 "task and record the truth: videos, segmentation, object positions.")
    parser.add_argument("task", help="Lift, Stack or PickPlaceCan")
    parser.add_argument("seed_folder", help="what anchordream-robosuite-record wrote (<task>.hdf5)")
    parser.add_argument("expand_output", help="the run's output folder (trajectories/, expand/seeds/)")
    parser.add_argument("out", help="output folder")
    parser.add_argument("--cameras", nargs="+", default=["agentview"])
    parser.add_argument("--width", type=int, default=96)
    parser.add_argument("--height", type=int, default=96)
    parser.add_argument("--limit", type=int, default=None, help="replay the first N trajectories only")
    parser.add_argument("--per-seed", type=int, default=None,
                        help="replay the first N trajectories of each seed only (a sample spread over the seeds)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    parser.add_argument("--video", type=video_encoding, default=None, metavar="CODEC[:PIX_FMT[:CRF]]", help=HELP)
    args = parser.parse_args(argv)
    try:
        task_spec(args.task)
        seed_folder, run = Path(args.seed_folder), Path(args.expand_output)
        if not seed_folder.is_dir():
            raise AnchorDreamError(f"seed folder {seed_folder} not found")
        trajectories = per_seed(load_trajectories(run / "trajectories"), args.per_seed)[:args.limit]
        segmented = run / "expand" / "seeds"
        seeds = {t.id: t for t in load_trajectories(segmented)} if segmented.is_dir() else {}
        index = replay(args.task, seed_folder / f"{args.task}.hdf5", trajectories, seeds, args.out,
                       cameras=args.cameras, width=args.width, height=args.height, overwrite=args.overwrite,
                       video=args.video)
    except AnchorDreamError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    done = sum(e["success"] for e in index["episodes"])
    print(f"{args.task}: {len(index['episodes'])} trajectories replayed, {done} succeeded -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
