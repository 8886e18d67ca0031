"""The write stage: the synthetic dataset, one episode per trajectory.

Each episode pairs a trajectory's state and action with its generated video split back into
the cameras' views, under its task text (a policy's instruction, not the video model's
prompt). A trajectory read from a dataset carries its :class:`~anchordream.recording.Recording`:
state and action are then written in the seed's own feature names, units, signs and action
kind (joint targets ``lag`` frames ahead, joint deltas, TCP poses or robosuite OSC deltas
from the embodiment's FK), under the seed's robot type. Without one, the state is radians and
metres of opening and the action the next state, under the embodiment's name. The dataset
writer (``output.writer``) gets a fresh path beside ``dataset/`` to write, and the seed
dataset's path (for its ``include_seeds`` option) when its ``write`` takes ``seeds``. ``meta/anchordream_provenance.json``, recording how
the dataset was made, goes in, and then the complete dataset is swapped with one this
pipeline wrote before (:func:`anchordream.atomic.replace_dir`): a run killed at any point
leaves the old dataset or the new one there. Anybody else's folder is never overwritten.
The writer may start before the videos are all made: ``anchordream synthesize`` hands it each
episode, in the trajectories' order, as soon as its video is (``wait_for``).

A writer whose ``write`` takes ``seed_episodes`` gets :func:`seed_episodes`, the seed demos
as episodes in the dataset's own space (their recorded videos, state and action as the seed
reader read them), for it to write ahead of the synthetic ones (the lerobot writer's
``rewrite_seeds``): a merged dataset then holds one action space even where the reader
changed it from the recording's.

Each episode's consistency score (``generated/index.json``, see :mod:`anchordream.consistency`)
goes into its provenance. With ``consistency.min_score`` set, an episode scored below it is
left out (:class:`~anchordream.consistency.filtering.Selection`); the provenance lists the
episodes left out, with their scores.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .. import atomic
from ..consistency.filtering import Selection
from ..errors import AnchorDreamError
from ..plugins import get_manager
from ..tiling import untile
from ..trajectory import Trajectory
from ..video import read_video
from .seeds import read_seeds_report, seed_episode_numbers, seed_reader

DATASET = "dataset"
PROVENANCE = "anchordream_provenance.json"


def state_and_action(traj: Trajectory, robot) -> dict[str, Any]:
    """The episode's ``state``, ``action``, their feature names and element names: in the seed
    recording's space when the trajectory has one, else radians / metres with the next state
    as the action."""
    rec = traj.recording
    if rec is None:
        names = [*robot.joint_names, "gripper"]
        state = np.concatenate([traj.joints, traj.gripper[:, None]], axis=1)
        action = np.concatenate([state[1:], state[-1:]], axis=0)   # absolute targets: the next state
        return {"state": state, "action": action, "state_names": names, "action_names": names}
    state = rec.encode_state(traj.joints, traj.gripper)
    if rec.action is None:
        action, action_feature, action_names = np.concatenate([state[1:], state[-1:]]), "action", rec.state.names
    else:
        tcp = robot.fk(traj.joints, "tcp") if rec.action_kind in ("absolute_ee", "delta_ee", "osc_pose") else None
        action = rec.encode_action(traj.joints, traj.gripper, tcp)
        action_feature, action_names = rec.action.feature, rec.action.names
    return {"state": state, "action": action, "state_feature": rec.state.feature,
            "action_feature": action_feature, "state_names": rec.state.names, "action_names": action_names}


def seed_episodes(run) -> Iterator[dict[str, Any]]:
    """The seed demos (those :func:`~.seeds.read_seeds` keeps), each as an episode like the
    synthetic ones: its recorded camera videos (the run's cameras), its state and action in the
    dataset's space (:func:`state_and_action`); read one at a time."""
    m = run.manifest
    seeds, cleaning = read_seeds_report(run)
    reader = seed_reader(run)
    if not hasattr(reader, "read_videos"):
        raise AnchorDreamError(f"dataset_reader {m.seed.reader!r} cannot read videos; writing the seed "
                               "episodes needs their recorded videos (the lerobot reader reads them)")
    cameras = [c.name for c in run.cameras]
    for traj, episode in zip(seeds, seed_episode_numbers(run, cleaning)):
        (views,) = reader.read_videos(m.seed.path, [episode], cameras=cameras)
        lengths = {len(v) for v in views.values()}
        if lengths != {len(traj)}:
            raise AnchorDreamError(f"seed episode {episode}: its videos have {sorted(lengths)} frames but its "
                                   f"trajectory {len(traj)} steps (cleaning dropped frames?); set "
                                   "seed.cleaning to keep every frame, or rewrite_seeds: false")
        yield {"videos": views, "task": traj.task or m.seed.task or m.task or "",
               "provenance": {"id": traj.id, "dataset_episode": int(episode)},
               **state_and_action(traj, run.embodiment)}


def robot_type(trajectories: list[Trajectory], robot) -> str:
    """The seed recording's robot type (what LeRobot policies and tools key on), else the embodiment's name."""
    recorded = next((t.recording.robot_type for t in trajectories if t.recording and t.recording.robot_type), None)
    return recorded or robot.name


def selection(run, index: Mapping[str, Any]) -> Selection | None:
    """The filter ``consistency.min_score`` asks for, over the generate stage's ``index`` (None: keep all)."""
    min_score = run.manifest.consistency.min_score
    return None if min_score is None else Selection(min_score, index)


def episodes(run, trajectories: list[Trajectory], wait_for: Callable[[Trajectory], None] | None = None,
             index: Mapping[str, Any] | None = None, selection: Selection | None = None) -> Iterator[dict[str, Any]]:
    """The episodes, in the order of ``trajectories``; ``wait_for(traj)`` returns once its
    video is there (the pipeline generates them while the writer writes); ``index``: the
    generate stage's (the videos' scores); ``selection``: which episodes to keep."""
    m = run.manifest
    index = {} if index is None else index
    for traj in trajectories:
        if wait_for is not None:
            wait_for(traj)
        if selection is not None and not selection.keeps(traj.id):
            continue
        frames, _ = read_video(run.out / "generated" / f"{traj.id}.mp4")
        score = index.get(traj.id, {}).get("consistency")
        yield {"videos": {c.name: v for c, v in zip(run.cameras, untile(frames, run.layout))},
               "task": traj.task or m.seed.task or m.task or "",
               "provenance": {"id": traj.id, "seed_id": traj.provenance.get("seed_id"),
                              "seed_episode": traj.provenance.get("episode"),
                              **({"consistency": score["score"]} if score else {})},
               **state_and_action(traj, run.embodiment)}


def write(run, trajectories: list[Trajectory], provenance: dict[str, Any], replace_ours: bool,
          wait_for: Callable[[Trajectory], None] | None = None, index: Mapping[str, Any] | None = None,
          selection: Selection | None = None) -> Path:
    """Write the dataset to ``<output>/dataset``; ``replace_ours``: an existing one is ours;
    ``wait_for(traj)``: called before each episode is read, returns once its video is there;
    ``index``: the generate stage's (scores, into the provenance); ``selection``: the episodes
    to keep (its ``dropped`` lists the others once this returns)."""
    m = run.manifest
    target = run.out / DATASET
    fps = {t.fps for t in trajectories}
    if len(fps) != 1:
        raise AnchorDreamError(f"trajectories have different fps {sorted(fps)}; a dataset has one fps")
    if (target.exists() or target.is_symlink()) and not replace_ours:
        raise AnchorDreamError(f"{target} exists and was not written by this pipeline; move it away")
    writer = get_manager().create("dataset_writer", m.output.writer, **m.output.params)
    index = {} if index is None else index
    with atomic.staging_dir(target) as staging:
        accepts = inspect.signature(writer.write).parameters
        extra = {"seeds": m.seed.path} if "seeds" in accepts else {}
        if "seed_episodes" in accepts:
            extra["seed_episodes"] = functools.partial(seed_episodes, run)
        try:
            writer.write(staging, episodes(run, trajectories, wait_for, index, selection), fps.pop(),
                         robot_type=robot_type(trajectories, run.embodiment), **extra)
        except AnchorDreamError:
            if selection is not None and len(selection.dropped) == len(trajectories):
                best = max(d["score"] for d in selection.dropped)
                raise AnchorDreamError(f"every episode scored below consistency.min_score {selection.min_score:g} "
                                       f"(the best {best:.3f}): no dataset written; lower min_score or look at "
                                       f"{run.out / 'generated'} (consistency.png, index.json)") from None
            raise
        dropped = {d["id"] for d in selection.dropped} if selection is not None else set()
        (staging / "meta").mkdir(exist_ok=True)
        atomic.write_json(staging / "meta" / PROVENANCE, {
            **provenance,
            "trajectories": [{"id": t.id, **t.provenance, **_score(index, t.id)}
                             for t in trajectories if t.id not in dropped],
            **({"consistency": {"min_score": selection.min_score, "dropped": list(selection.dropped)}}
               if selection is not None else {})})
    return target


def _score(index: Mapping[str, Any], trajectory_id: str) -> dict[str, Any]:
    score = index.get(trajectory_id, {}).get("consistency")
    return {"consistency": {k: v for k, v in score.items() if k != "segmenter"}} if score else {}
