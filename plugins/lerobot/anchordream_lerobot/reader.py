"""The ``lerobot`` dataset_reader: seed demos from a local LeRobot v3 dataset.

Read with lerobot's own ``LeRobotDataset`` (offline, from ``root``); only the tabular
features are loaded, videos stay on disk. One :class:`~anchordream.Trajectory` per episode,
id ``episode_<index>``, with the episode's task text and the dataset and episode in its
provenance.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from anchordream.errors import AnchorDreamError
from anchordream.trajectory import Trajectory

from .features import ReaderParams, parse_ref, select


def open_dataset(path: Path, repo_id: str | None, episodes: list[int] | None = None):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    path = Path(path)
    if not (path / "meta" / "info.json").is_file():
        raise AnchorDreamError(f"{path} is not a LeRobot v3 dataset (no meta/info.json); "
                               "point seed.path at the dataset's root folder")
    try:
        return LeRobotDataset(repo_id or f"local/{path.name}", root=path, episodes=episodes,
                              download_videos=False, video_backend="pyav")
    except (OSError, ValueError, KeyError) as exc:
        raise AnchorDreamError(f"cannot read LeRobot dataset {path}: {exc}") from None


class LeRobotReader:
    name = "lerobot"
    Params = ReaderParams

    def __init__(self, **params):
        self.params = ReaderParams(**params)

    def check_features(self, features: dict, path: Path) -> None:
        """Every mapped feature exists (cameras as video or image features)."""
        p = self.params
        mapped = {"joints": p.joints, "gripper": p.gripper, "actions": p.actions,
                  **{f"cameras.{cam}": ref for cam, ref in p.cameras.items()}}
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

    def read(self, path: str | Path, episodes: list[int] | None = None) -> list[Trajectory]:
        path = Path(path)
        ds = open_dataset(path, self.params.repo_id, episodes)
        self.check_features(ds.meta.features, path)
        if ds.meta.total_episodes == 0:
            raise AnchorDreamError(f"seed dataset {path} has no episodes; record some first")
        if episodes is not None:
            unknown = sorted(set(episodes) - set(range(ds.meta.total_episodes)))
            if unknown:
                raise AnchorDreamError(f"seed.episodes: {unknown} not in {path} "
                                       f"(it has episodes 0..{ds.meta.total_episodes - 1})")
        p = self.params
        table = ds.hf_dataset.with_format("numpy")
        episode_of = np.asarray(table["episode_index"])
        frame_of = np.asarray(table["frame_index"])
        joints_all = select(table[parse_ref(p.joints)[0]], p.joints)
        if joints_all.ndim == 1:
            joints_all = joints_all[:, None]
        grip_all = (select(table[parse_ref(p.gripper)[0]], p.gripper).reshape(len(episode_of), -1)[:, 0]
                    * p.gripper_scale) if p.gripper else np.zeros(len(episode_of))
        tasks = {int(i): str(t) for t, i in zip(ds.meta.tasks.index, ds.meta.tasks["task_index"])}
        task_of = np.asarray(table["task_index"])
        out = []
        for ep in (episodes if episodes is not None else range(ds.meta.total_episodes)):
            rows = np.flatnonzero(episode_of == ep)
            rows = rows[np.argsort(frame_of[rows])]
            if len(rows) == 0:
                raise AnchorDreamError(f"seed dataset {path}: episode {ep} is empty; leave it out "
                                       "with seed.episodes")
            out.append(Trajectory(
                joints=joints_all[rows], gripper=grip_all[rows], fps=float(ds.fps),
                embodiment=ds.meta.robot_type or "", task=tasks.get(int(task_of[rows[0]]), ""),
                id=f"episode_{ep:06d}",
                provenance={"dataset": str(path), "episode": int(ep), "reader": "lerobot"}))
        return out
