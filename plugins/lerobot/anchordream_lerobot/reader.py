"""The ``lerobot`` dataset_reader: seed demos from a local LeRobot v3 dataset.

Read with lerobot's own ``LeRobotDataset`` (offline, from ``root``); ``read`` loads only the
tabular features, videos stay on disk. One :class:`~anchordream.Trajectory` per episode,
id ``episode_<index>``, with the episode's task text and the dataset and episode in its
provenance. ``read_videos`` decodes the mapped cameras' videos with PyAV (training pairs them
with renders of the same episodes); the dataset object itself decodes with
:func:`~.decoding.video_backend`.

Every trajectory carries the dataset's :class:`~anchordream.recording.Recording`: which
elements of the state vector (by info.json's ``names``) are the joints and the gripper, in
what units, signs and offsets (``q_rad = sign * value * unit + offset``; the gripper from its
range or length unit to metres), and what the ``action`` feature holds: declared with
``action_kind``, or inferred by fitting absolute joint targets 0..3 frames ahead (each joint's
sign fitted, so a driver that flips some joints' signs in its actions is found) and joint
deltas to the states, each candidate's RMS residual (rad) kept in ``action_fit``. Unset
parameters come from the embodiment descriptor's ``recording:``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from anchordream.errors import AnchorDreamError
from anchordream.recording import (
    MAX_LAG,
    GripperMap,
    JointMap,
    Layout,
    Recording,
    infer_action,
    joint_action_fit,
    layout,
    same_elements,
)
from anchordream.trajectory import Trajectory

from .decoding import video_backend
from .features import ReaderParams, parse_ref


def open_dataset(path: Path, repo_id: str | None, episodes: list[int] | None = None):
    from datasets.exceptions import DatasetGenerationError
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    path = Path(path)
    if not (path / "meta" / "info.json").is_file():
        raise AnchorDreamError(f"{path} is not a LeRobot v3 dataset (no meta/info.json); "
                               "point seed.path at the dataset's root folder")
    check_tables(path)
    try:
        return LeRobotDataset(repo_id or f"local/{path.name}", root=path, episodes=episodes,
                              download_videos=False, video_backend=video_backend())
    except (OSError, ValueError, KeyError) as exc:
        raise AnchorDreamError(f"cannot read LeRobot dataset {path}: {exc}") from None
    except DatasetGenerationError as exc:   # a table whose footer reads but whose data does not
        cause = str(exc.__cause__ or exc).splitlines()[0]
        raise AnchorDreamError(f"cannot read LeRobot dataset {path}: {cause}; a data file is damaged or "
                               "does not match meta/info.json: copy the dataset again") from None


def check_tables(path: Path) -> None:
    """Every parquet file of the dataset opens, and its data has the columns and vector widths
    ``meta/info.json`` gives (videos are files of their own); lerobot's errors for these are
    tracebacks."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    features = _features(path)
    columns = {name for name, feature in features.items() if feature.get("dtype") != "video"}
    data = sorted(path.glob("data/*/*.parquet"))
    for table in data + sorted(path.glob("meta/**/*.parquet")):
        name = table.relative_to(path)
        try:
            schema = pq.read_schema(table)
        except (pa.ArrowException, OSError) as exc:
            raise AnchorDreamError(f"seed dataset {path}: {name} is damaged or incomplete ({exc}); "
                                   "copy the dataset again") from None
        if table not in data:
            continue
        if set(schema.names) != columns:
            differ = ", ".join(repr(c) for c in sorted(set(schema.names) ^ columns))
            raise AnchorDreamError(f"seed dataset {path}: {name} and meta/info.json's features differ in "
                                   f"{differ}; a dataset's data columns are its non-video features")
        for column in schema:
            shape = features.get(column.name, {}).get("shape")
            if (pa.types.is_fixed_size_list(column.type) and isinstance(shape, list) and len(shape) == 1
                    and column.type.list_size != shape[0]):
                raise AnchorDreamError(
                    f"seed dataset {path}: {name} holds {column.type.list_size} values per frame in "
                    f"{column.name!r} but meta/info.json gives shape {shape}; make features.{column.name}.shape "
                    f"[{column.type.list_size}] in meta/info.json, or rewrite the data")


def _features(path: Path) -> dict:
    """``meta/info.json``'s features: {name: {dtype, shape, ...}}."""
    try:
        info = json.loads((path / "meta" / "info.json").read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise AnchorDreamError(f"seed dataset {path}: meta/info.json is not valid JSON ({exc}); "
                               "copy the dataset again") from None
    features = info.get("features") if isinstance(info, dict) else None
    if not isinstance(features, dict) or not all(isinstance(f, dict) for f in features.values()):
        raise AnchorDreamError(f"seed dataset {path}: meta/info.json has no features table; copy the "
                               "dataset again")
    return features


def element_names(feature: dict, name: str) -> list[str]:
    """The element names of a vector feature: info.json ``names`` as a list, or a dict of lists
    (older recorders: ``{"motors": [...]}``), else the indices."""
    names = feature.get("names")
    if isinstance(names, dict):
        names = [n for part in names.values() for n in (part if isinstance(part, list) else [part])]
    width = int(np.prod(feature.get("shape") or [1]))
    if not isinstance(names, list) or len(names) != width:
        return [str(i) for i in range(width)]
    return [str(n) for n in names]


def _range_names(names: list[str], part) -> list[str]:
    return names if part is None else (names[part] if isinstance(part, slice) else [names[part]])


class LeRobotReader:
    name = "lerobot"
    Params = ReaderParams

    def __init__(self, **params):
        # validated here, not only by the registry: nested maps (joints, gripper) become models
        self.params = ReaderParams.model_validate(params)
        rec, p = self.params.recording, self.params
        legacy = p.joints is None and rec is None
        self.joints = p.joints if p.joints is not None else (rec.joints if rec else "observation.state[0:-1]")
        self.state = p.state or (rec.state if rec else None) or (
            parse_ref(self.joints)[0] if isinstance(self.joints, str) else "observation.state")
        if p.gripper is not None:
            self.gripper = p.gripper or None
        elif rec is not None:
            self.gripper = rec.gripper
        else:
            self.gripper = "observation.state[-1]" if legacy or isinstance(self.joints, str) else None
        self.actions_given = p.actions is not None or (rec is not None and rec.action is not None)
        self.actions = (p.actions or None) if p.actions is not None else (rec.action if rec else "action")
        self.action_kind = p.action_kind or (rec.action_kind if rec else "infer")
        self.action_joints = p.action_joints or (rec.action_joints if rec else None)
        self.action_gripper = p.action_gripper or (rec.action_gripper if rec else None)
        self.osc = (p.osc_position_max or (rec.osc_position_max if rec else 0.05),
                    p.osc_rotation_max or (rec.osc_rotation_max if rec else 0.5))

    def cameras(self, features: dict) -> dict[str, str]:
        """camera -> image feature: the mapped ones, else every video feature."""
        if self.params.cameras:
            return dict(self.params.cameras)
        return {name.removeprefix("observation.images."): name for name, f in features.items()
                if f.get("dtype") == "video" and name.startswith("observation.images.")}

    def check_features(self, features: dict, path: Path) -> None:
        """Every mapped feature exists (cameras as video or image features)."""
        mapped = {"state" if not isinstance(self.joints, str) else "joints": self.state,
                  "gripper": self.gripper if isinstance(self.gripper, str) else None,
                  "actions": self.actions if self.actions_given else None,
                  **{f"cameras.{cam}": ref for cam, ref in self.params.cameras.items()}}
        for field, ref in mapped.items():
            if ref is None:
                continue
            name, _ = parse_ref(ref)
            if name not in features:
                raise AnchorDreamError(
                    f"seed dataset {path} has no feature {name!r} (mapped as seed.params.{field}); "
                    f"its features: {', '.join(features)}; fix the mapping in the manifest")
            if field.startswith("cameras.") and features[name].get("dtype") not in ("video", "image"):
                raise AnchorDreamError(f"seed.params.{field}: feature {name!r} is "
                                       f"{features[name].get('dtype')}, not a video or image feature")

    def state_layout(self, features: dict, first: np.ndarray, path: Path) -> Layout:
        """The state vector's layout: which elements are the joints and the gripper, in what units."""
        p = self.params
        names = element_names(features[self.state], self.state)
        if isinstance(self.joints, str):
            _, part = parse_ref(self.joints)
            picked = _range_names(list(range(len(names))), part)
            joints = [JointMap(feature=str(i), unit=p.unit) for i in picked]
        else:
            joints = self.joints
        gripper = self.gripper
        if isinstance(gripper, str):
            feature, part = parse_ref(gripper)
            if feature != self.state or isinstance(part, slice):
                raise AnchorDreamError(f"seed.params.gripper {gripper!r}: map the gripper to one element "
                                       f"of the state feature {self.state!r} (e.g. {self.state}[6])")
            index = (part if part is not None else 0) % len(names)
            gripper = GripperMap(feature=str(index), unit="m") if p.gripper_scale == 1.0 else \
                GripperMap(feature=str(index), range=[0.0, 1.0 / p.gripper_scale], max_opening=1.0)
        if gripper is not None and gripper.max_opening is None and p.max_opening is not None:
            gripper = gripper.model_copy(update={"max_opening": p.max_opening})
        return layout(self.state, names, joints, gripper, first)

    def action_recording(self, features: dict, state: Layout, episodes, path: Path) -> dict:
        """The action part of the :class:`Recording`: its layout, kind, lag and fit."""
        if self.actions is None or self.actions not in features:
            return {}
        names = element_names(features[self.actions], self.actions)
        kind = self.action_kind
        out = {"osc_position_max": self.osc[0], "osc_rotation_max": self.osc[1]}
        if kind in ("absolute_ee", "delta_ee", "osc_pose"):
            # six pose values, then the gripper (a command in [-1, 1] for osc_pose)
            gripper = self.action_gripper
            if gripper is None and len(names) > 6:
                gripper = (GripperMap(feature=names[6], range=[-1.0, 1.0], max_opening=1.0) if kind == "osc_pose"
                           else state.gripper_map.model_copy(update={"feature": names[6]}) if state.gripper_map
                           else None)
            return {**out, "action": layout(self.actions, names, [], gripper), "action_kind": kind}
        if kind == "infer":
            try:
                kind, lag, lay, fits = infer_action(state, names, episodes, self.actions, self.action_gripper)
            except AnchorDreamError:
                if self.actions_given:
                    raise
                return {}   # actions nobody asked about, unlike the state: written as the next state
            return {**out, "action": lay, "action_kind": kind, "action_lag": lag, "action_fit": fits}
        if self.action_joints is not None:
            gripper = self.action_gripper or (state.gripper_map.model_copy(
                update={"feature": state.names[state.gripper]}) if state.gripper is not None
                and state.names[state.gripper] in names else None)
            lay = layout(self.actions, names, self.action_joints, gripper)
        else:
            lay = same_elements(state, names, self.actions, self.action_gripper)
        fits = {lag: joint_action_fit(kind, lag, state, lay, episodes)
                for lag in (range(MAX_LAG + 1) if kind == "absolute_joints" else [1])}
        lag = min(fits, key=lambda k: fits[k] if fits[k] == fits[k] else float("inf"))
        return {**out, "action": lay, "action_kind": kind, "action_lag": lag, "action_fit": {kind: fits[lag]}}

    def read(self, path: str | Path, episodes: list[int] | None = None) -> list[Trajectory]:
        path = Path(path)
        # every episode's table (videos stay on disk): the recording, its action fit included,
        # is the dataset's, whichever episodes are read
        ds = open_dataset(path, self.params.repo_id)
        features = ds.meta.features
        self.check_features(features, path)
        if ds.meta.total_episodes == 0:
            raise AnchorDreamError(f"seed dataset {path} has no episodes; record some first")
        if episodes is not None:
            unknown = sorted(set(episodes) - set(range(ds.meta.total_episodes)))
            if unknown:
                raise AnchorDreamError(f"seed.episodes: {unknown} not in {path} "
                                       f"(it has episodes 0..{ds.meta.total_episodes - 1})")
        has_actions = self.actions in features and self.actions is not None
        # the columns at once: a column of a numpy-formatted dataset is read row by row (2505
        # rows of 5 columns: 1.0 s against 0.01 s here, most of an expansion's start)
        table = ds.hf_dataset.select_columns(["episode_index", "frame_index", "task_index", self.state,
                                              *([self.actions] if has_actions else [])]).with_format("numpy")[:]
        episode_of = np.asarray(table["episode_index"])
        frame_of = np.asarray(table["frame_index"])
        state_all = np.asarray(table[self.state], dtype=np.float64).reshape(len(episode_of), -1)
        action_all = (np.asarray(table[self.actions], dtype=np.float64).reshape(len(episode_of), -1)
                      if has_actions else None)
        tasks = {int(i): str(t) for t, i in zip(ds.meta.tasks.index, ds.meta.tasks["task_index"])}
        task_of = np.asarray(table["task_index"])
        rows_of = {}
        for ep in (episodes if episodes is not None else range(ds.meta.total_episodes)):
            rows = np.flatnonzero(episode_of == ep)
            if len(rows) == 0:
                raise AnchorDreamError(f"seed dataset {path}: episode {ep} is empty; leave it out "
                                       "with seed.episodes")
            rows_of[ep] = rows[np.argsort(frame_of[rows])]
        every = [np.flatnonzero(episode_of == ep) for ep in range(ds.meta.total_episodes)]
        every = [rows[np.argsort(frame_of[rows])] for rows in every if len(rows)]
        state = self.state_layout(features, state_all[every[0][0]], path)
        recorded = [(state_all[r], action_all[r]) for r in every] if action_all is not None else []
        recording = Recording(
            format="lerobot", robot_type=self.params.robot_type or ds.meta.robot_type or
            (self.params.recording.robot_type if self.params.recording else None),
            fps=float(ds.fps), state=state, cameras=self.cameras(features), source=str(path),
            **self.action_recording(features, state, recorded, path))
        out = []
        for ep, rows in rows_of.items():
            joints, grip = recording.decode_state(state_all[rows])
            out.append(Trajectory(
                joints=joints, gripper=grip, fps=float(ds.fps),
                embodiment=ds.meta.robot_type or "", task=tasks.get(int(task_of[rows[0]]), ""),
                id=f"episode_{ep:06d}", recording=recording,
                provenance={"dataset": str(path), "episode": int(ep), "reader": "lerobot"}))
        return out

    def read_videos(self, path: str | Path, episodes: list[int] | None = None,
                    cameras: list[str] | None = None) -> list[dict[str, np.ndarray]]:
        """Per episode (the order of :meth:`read`), {camera: (T, H, W, 3) uint8} for ``cameras``
        (default: every mapped camera), decoded from the dataset's video files with PyAV."""
        path = Path(path)
        ds = open_dataset(path, self.params.repo_id, episodes)
        self.check_features(ds.meta.features, path)
        mapped = self.cameras(ds.meta.features)
        cameras = list(mapped) if cameras is None else cameras
        if not cameras:
            raise AnchorDreamError("no camera is mapped to a video feature; add seed.params.cameras "
                                   "{camera: observation.images.<camera>} to the manifest")
        for cam in cameras:
            if cam not in mapped:
                raise AnchorDreamError(
                    f"camera {cam!r} is not mapped to a video feature; add seed.params.cameras.{cam}: "
                    f"observation.images.<name> (mapped: {', '.join(mapped) or 'none'})")
            feature = parse_ref(mapped[cam])[0]
            if ds.meta.features[feature].get("dtype") != "video":
                raise AnchorDreamError(f"seed.params.cameras.{cam}: feature {feature!r} is stored as "
                                       f"{ds.meta.features[feature].get('dtype')} images; only video features are read")
        episode_of = np.asarray(ds.hf_dataset.with_format("numpy")["episode_index"])
        out = []
        for ep in (episodes if episodes is not None else range(ds.meta.total_episodes)):
            length = int(np.count_nonzero(episode_of == ep))
            meta = ds.meta.episodes[int(ep)]
            views = {}
            for cam in cameras:
                feature = parse_ref(mapped[cam])[0]
                frames = _decode_span(path / ds.meta.get_video_file_path(int(ep), feature),
                                      float(meta[f"videos/{feature}/from_timestamp"]), length, float(ds.fps))
                if len(frames) != length:
                    raise AnchorDreamError(
                        f"seed dataset {path}: episode {ep} has {length} frames but its {feature!r} video "
                        f"has {len(frames)}; the dataset's videos and tables disagree (re-encode or drop it)")
                views[cam] = frames
            out.append(views)
        return out


def _decode_span(video: Path, start: float, count: int, fps: float) -> np.ndarray:
    """``count`` frames (count, H, W, 3) uint8 of ``video`` from ``start`` seconds on (fewer if
    the file ends first); frames are matched to timestamps within half a frame."""
    import av

    if not video.is_file():
        raise AnchorDreamError(f"video file {video} is missing; the dataset is incomplete")
    half = 0.5 / fps
    frames = []
    with av.open(str(video)) as container:
        stream = container.streams.video[0]
        container.seek(max(0, int((start - half) / stream.time_base)), stream=stream, backward=True)
        for frame in container.decode(stream):
            when = float(frame.pts * stream.time_base)
            if when < start - half:
                continue
            if len(frames) == count or when >= start + (count - 0.5) / fps:
                break
            frames.append(frame.to_ndarray(format="rgb24"))
    return np.stack(frames) if frames else np.zeros((0, 0, 0, 3), np.uint8)
