"""The ``lerobot`` dataset_writer: synthetic episodes as a LeRobot v3 dataset.

``write(path, episodes, fps, robot_type=None)`` takes episodes as mappings with ``videos``
(camera name -> (T, H, W, 3) uint8 frames), ``state`` (T, d) and ``action`` (T, d) float
arrays and ``task`` (text; each frame carries it, so ``meta/tasks.parquet`` and the episode's
``tasks`` hold it as LeRobot's recorder writes them), optionally ``state_names`` /
``action_names``. ``robot_type`` (the embodiment's name, as ``lerobot-record`` stores
``robot.name``) goes to ``meta/info.json`` unless the writer's ``robot_type`` parameter is set.
The dataset is built with ``LeRobotDataset.create / add_frame / save_episode / finalize`` in a
temporary folder next to ``path`` and renamed into place once complete, so a failure never
leaves half a dataset. Features: ``observation.state``, ``action``,
``observation.images.<camera>`` (an episode's ``state_feature`` / ``action_feature`` rename
the first two, to the seed's own).

``write(..., seeds=<seed dataset>)`` with the ``include_seeds`` parameter copies the seed
dataset's episodes, frames, videos and all, ahead of the synthetic ones (LeRobot's own
``aggregate_datasets``); the synthetic episodes then take the seed's features, fps and robot
type, and must match them. ``meta/anchordream_episodes.json`` says, per episode index,
whether it is a seed or a synthetic episode and which seed episode it came from (each
episode's ``provenance`` mapping).

With ``rewrite_seeds`` as well, the seed episodes are not copied as recorded: ``write(...,
seed_episodes=...)`` gives them as episodes like the synthetic ones (the pipeline's
:func:`anchordream.stages.write.seed_episodes`: each seed's recorded videos, its state and
action in the dataset's space, as the seed reader's parameters read them), and they are
written first, frame by frame, in the same features. That is how a dataset whose action space
differs from the recording's (the reader's ``actions: false``: the next state, absolute joint
targets, where a robosuite recording holds OSC deltas) still holds its seeds, in one action
space.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import os
import shutil
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from anchordream import atomic
from anchordream.errors import AnchorDreamError

from .features import VideoEncoding, WriterParams
from .scheduling import KeepScheduling

#: SVT-AV1, lerobot's default encoder, dies with SIGFPE on smaller frames (seen at 16 px)
MIN_VIDEO_SIZE = 32


def quiet_lerobot() -> None:
    """Keep LeRobot's writing to our own progress bars: SVT-AV1 prints its whole
    configuration per video at its default log level (errors only, unless the user chose a
    level); after each video LeRobot hands FFmpeg's log back to FFmpeg's own printer, whose
    default level (info) lets the mp4 muxer print "Starting second pass" per video (warnings
    and errors still print); and Hugging Face datasets prints a progress bar per saved episode."""
    os.environ.setdefault("SVT_LOG", "1")
    import av
    from datasets.utils.logging import disable_progress_bar

    av.logging.set_libav_level(av.logging.WARNING)
    disable_progress_bar()


EPISODES = "anchordream_episodes.json"


def _keys(ep: Mapping[str, Any]) -> tuple[str, str]:
    return ep.get("state_feature") or "observation.state", ep.get("action_feature") or "action"


def _features(first: Mapping[str, Any], use_videos: bool) -> dict:
    state, action = np.asarray(first["state"]), np.asarray(first["action"])
    state_key, action_key = _keys(first)
    feats = {
        state_key: {"dtype": "float32", "shape": (state.shape[1],),
                    "names": list(first.get("state_names") or [f"s{i}" for i in range(state.shape[1])])},
        action_key: {"dtype": "float32", "shape": (action.shape[1],),
                     "names": list(first.get("action_names") or [f"a{i}" for i in range(action.shape[1])])},
    }
    for cam, frames in first.get("videos", {}).items():
        h, w = np.asarray(frames).shape[1:3]
        if use_videos and min(h, w) < MIN_VIDEO_SIZE:
            raise AnchorDreamError(f"camera {cam!r}: {w}x{h} frames are too small for lerobot's video "
                                   f"encoder (it crashes below {MIN_VIDEO_SIZE} px); render larger or "
                                   "set output.params.use_videos: false")
        feats[f"observation.images.{cam}"] = {"dtype": "video" if use_videos else "image",
                                              "shape": (h, w, 3), "names": ["height", "width", "channels"]}
    return feats


def _seed_features(seeds: Path, ours: dict) -> tuple[dict, int, str | None]:
    """The seed dataset's features (what the synthetic episodes must match), fps and robot type."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.utils.constants import DEFAULT_FEATURES

    if not (Path(seeds) / "meta" / "info.json").is_file():
        raise AnchorDreamError(f"include_seeds copies a LeRobot seed dataset, and {seeds} is not one; set "
                               "output.params.include_seeds: false (or convert the seeds to LeRobot first)")
    meta = LeRobotDatasetMetadata(f"local/{Path(seeds).name}", root=seeds)
    theirs = {k: {key: v for key, v in f.items() if key != "info"}
              for k, f in meta.features.items() if k not in DEFAULT_FEATURES}
    if set(theirs) != set(ours):
        raise AnchorDreamError(
            f"include_seeds: the seed dataset {seeds} has features {sorted(theirs)} but the synthetic episodes "
            f"have {sorted(ours)}; render the seed's cameras ({', '.join(k for k in theirs if k.startswith('observation.images.'))}) "
            "or set output.params.include_seeds: false")
    for key, feature in theirs.items():
        shape = tuple(feature["shape"])
        if shape != tuple(ours[key]["shape"]):
            fix = ("render at the seed's image size" if key.startswith("observation.images.") else
                   "set output.params.rewrite_seeds: true (the seeds written in the synthetic episodes' space)")
            raise AnchorDreamError(f"include_seeds: {key!r} is {shape} in the seed dataset but "
                                   f"{tuple(ours[key]['shape'])} in the synthetic episodes; {fix} "
                                   "or set output.params.include_seeds: false")
        if not key.startswith("observation.images.") and feature.get("names") != ours[key].get("names"):
            raise AnchorDreamError(f"include_seeds: {key!r} names {feature.get('names')} in the seed dataset but "
                                   f"{ours[key].get('names')} in the synthetic episodes (another space); set "
                                   "output.params.rewrite_seeds: true (the seeds written in the synthetic "
                                   "episodes' space) or include_seeds: false")
        if feature["dtype"] != ours[key]["dtype"]:
            raise AnchorDreamError(f"include_seeds: {key!r} is {feature['dtype']} in the seed dataset but "
                                   f"{ours[key]['dtype']} in the synthetic episodes; set "
                                   "output.params.use_videos to match, or include_seeds: false")
    return {k: {**v, "shape": tuple(v["shape"])} for k, v in theirs.items()}, int(meta.fps), meta.robot_type


def _check(i: int, ep: Mapping[str, Any], features: dict, kind: str = "synthetic") -> int:
    for key in ("state", "action", "task"):
        if key not in ep:
            raise AnchorDreamError(f"{kind} episode {i} has no {key!r}; an episode needs videos, "
                                   "state, action and task")
    n = len(ep["state"])
    if n == 0:
        raise AnchorDreamError(f"{kind} episode {i} has no frames")
    sizes = {"action": len(ep["action"]), **{f"video {c}": len(v) for c, v in ep.get("videos", {}).items()}}
    bad = {k: v for k, v in sizes.items() if v != n}
    if bad:
        raise AnchorDreamError(f"{kind} episode {i}: {n} states but {bad}; every stream needs one "
                               "value per frame")
    if _keys(ep)[0] not in features or _keys(ep)[1] not in features:
        raise AnchorDreamError(f"{kind} episode {i} names its state and action {_keys(ep)}, the first "
                               "episode did otherwise; every episode needs the same features")
    cams = {f"observation.images.{c}" for c in ep.get("videos", {})}
    expected = {k for k in features if k.startswith("observation.images.")}
    if cams != expected:
        raise AnchorDreamError(f"{kind} episode {i} has cameras {sorted(cams)}, the first episode "
                               f"had {sorted(expected)}; every episode needs the same cameras")
    for key, values in ((_keys(ep)[0], ep["state"]), (_keys(ep)[1], ep["action"])):
        if np.shape(values)[1:] != tuple(features[key]["shape"]):
            raise AnchorDreamError(f"{kind} episode {i}: {key!r} has {np.shape(values)[1:]} values per frame, "
                                   f"the dataset {tuple(features[key]['shape'])}; every episode needs the same")
    for cam, frames in ep.get("videos", {}).items():
        want = tuple(features[f"observation.images.{cam}"]["shape"])
        if np.shape(frames)[1:] != want:
            raise AnchorDreamError(f"{kind} episode {i}: camera {cam!r} frames are {np.shape(frames)[1:]}, the "
                                   f"dataset's {want}; render the cameras at the seed videos' size")
    return n


class LeRobotWriter:
    name = "lerobot"
    Params = WriterParams

    def __init__(self, **params):
        # the registry validated these against Params before building (Component.create)
        self.params = WriterParams.model_construct(**params)

    def write(self, path: str | Path, episodes: Iterable[Mapping[str, Any]], fps: float,
              robot_type: str | None = None, seeds: str | Path | None = None,
              seed_episodes: Callable[[], Iterable[Mapping[str, Any]]] | None = None) -> Path:
        """``seed_episodes()``: the seed episodes in the dataset's space (``rewrite_seeds``)."""
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        quiet_lerobot()
        path = Path(path)
        if path.exists() and not self.params.overwrite:
            raise AnchorDreamError(f"output dataset {path} already exists; remove it or set "
                                   "output.params.overwrite: true")
        if float(fps) != int(fps) or fps <= 0:
            raise AnchorDreamError(f"LeRobot datasets need a whole, positive fps; got {fps}")
        if self.params.include_seeds and seeds is None:
            raise AnchorDreamError("include_seeds: this write was given no seed dataset to copy; the "
                                   "pipeline passes seed.path (a LeRobot dataset)")
        rewrite = self.params.include_seeds and self.params.rewrite_seeds
        if rewrite and seed_episodes is None:
            raise AnchorDreamError("rewrite_seeds: this write was given no seed episodes to write; the "
                                   "pipeline gives them (anchordream synthesize)")
        episodes = iter(episodes)
        first = next(episodes, None)
        if first is None:
            raise AnchorDreamError("no synthetic episodes to write")
        robot_type = self.params.robot_type or robot_type
        features = _features(first, self.params.use_videos)
        if self.params.include_seeds and not rewrite and self.params.video is not None:
            raise AnchorDreamError("output.params.video encodes the episodes this writer writes, but include_seeds "
                                   "copies the seed videos as recorded: set rewrite_seeds: true (the seeds "
                                   "written and encoded like the synthetic ones) or remove output.params.video")
        if self.params.include_seeds and not rewrite:
            features, seed_fps, robot_type = _seed_features(Path(seeds), features)
            if seed_fps != int(fps):
                raise AnchorDreamError(f"include_seeds: the seed dataset runs at {seed_fps} fps, the synthetic "
                                       f"episodes at {fps}; leave time_rescale out or set include_seeds: false")
        tmp = atomic.unused_dir_name(path)   # LeRobotDataset.create makes the folder itself
        synthetic = atomic.unused_dir_name(tmp) if self.params.include_seeds and not rewrite else tmp
        repo_id = self.params.repo_id or f"local/{path.name}"
        scheduling = KeepScheduling()   # SVT-AV1 makes an encoding root process real-time
        ds = LeRobotDataset.create(repo_id, fps=int(fps), features=features, root=synthetic,
                                   robot_type=robot_type, use_videos=self.params.use_videos,
                                   video_backend="pyav", **self._encoder())
        sources = []
        try:
            if rewrite:
                for k, ep in enumerate(seed_episodes()):
                    self._add(ds, ep, _check(k, ep, features, "seed"), scheduling)
                    sources.append({"source": "seed", "seed_episode": k, **dict(ep.get("provenance") or {})})
            for i, ep in enumerate(itertools.chain([first], episodes)):
                self._add(ds, ep, _check(i, ep, features), scheduling)
                sources.append({"source": "synthetic", **dict(ep.get("provenance") or {})})
            ds.finalize()
            if self.params.include_seeds and not rewrite:
                seed_count = _aggregate(Path(seeds), synthetic, tmp, repo_id)
                sources = [{"source": "seed", "seed_episode": k} for k in range(seed_count)] + sources
            atomic.write_json(tmp / "meta" / EPISODES,
                              [{"episode_index": i, **src} for i, src in enumerate(sources)])
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        finally:
            scheduling.restore()
            if synthetic != tmp:
                shutil.rmtree(synthetic, ignore_errors=True)
        atomic.replace_dir(tmp, path)
        return path

    def _encoder(self) -> dict:
        """``LeRobotDataset.create``'s ``rgb_encoder`` for ``video`` (nothing: LeRobot's default)."""
        video = self.params.video
        if video is None:
            return {}
        video = VideoEncoding.model_validate(video)   # model_construct left a mapping as given
        try:
            from lerobot.configs.video import RGBEncoderConfig
        except ImportError as e:
            raise AnchorDreamError("output.params.video needs lerobot 0.7 or later (its RGBEncoderConfig); "
                                   "upgrade lerobot or remove output.params.video") from e
        try:
            return {"rgb_encoder": RGBEncoderConfig(vcodec=video.codec, pix_fmt=video.pix_fmt, crf=video.crf)}
        except ValueError as e:   # the encoder is missing from this FFmpeg, or refuses the format
            raise AnchorDreamError(f"output.params.video: {e}; choose another codec or pix_fmt") from e

    @staticmethod
    def _add(ds, ep: Mapping[str, Any], n: int, scheduling: KeepScheduling) -> None:
        """One episode of ``n`` frames, added frame by frame and saved; the process's scheduling
        then put back (:mod:`.scheduling`)."""
        from datasets.utils.logging import disable_progress_bar

        state_key, action_key = _keys(ep)
        state = np.asarray(ep["state"], dtype=np.float32)
        action = np.asarray(ep["action"], dtype=np.float32)
        videos = {f"observation.images.{c}": np.asarray(v, dtype=np.uint8) for c, v in ep.get("videos", {}).items()}
        for t in range(n):
            frame = {state_key: state[t], action_key: action[t], "task": str(ep["task"])}
            frame.update({k: v[t] for k, v in videos.items()})
            ds.add_frame(frame)
        # reading a dataset meanwhile (the seed episodes, rewrite_seeds) goes through LeRobot's
        # SuppressProgressBars, which turns Hugging Face's progress bars back on as it exits: a
        # "Map" bar per saved episode
        disable_progress_bar()
        ds.save_episode()
        scheduling.restore()


def _aggregate(seeds: Path, synthetic: Path, target: Path, repo_id: str) -> int:
    """The seed dataset's episodes, then the synthetic ones, as one dataset at ``target``
    (LeRobot's ``aggregate_datasets`` copies the data and video files); the seed episode count."""
    import logging

    from lerobot.datasets.aggregate import aggregate_datasets
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    logging.getLogger("lerobot.datasets.aggregate").setLevel(logging.WARNING)
    count = LeRobotDatasetMetadata(f"local/{seeds.name}", root=seeds).total_episodes
    try:
        # its progress bars (tqdm, to stderr, with no switch) stay off the terminal
        with contextlib.redirect_stderr(io.StringIO()):
            aggregate_datasets([f"local/{seeds.name}", f"local/{synthetic.name}"], repo_id,
                               roots=[seeds, synthetic], aggr_root=target)
    except ValueError as exc:
        raise AnchorDreamError(f"include_seeds: LeRobot cannot merge the seed dataset {seeds} with the "
                               f"synthetic episodes ({str(exc).splitlines()[0][:300]}); set "
                               "output.params.rewrite_seeds: true (the seeds written in the synthetic "
                               "episodes' space) or include_seeds: false") from None
    return count
