"""Training pairs: each seed demo's real camera videos beside a robot-only render of it.

For every seed episode the reader's real videos (``seed.params.cameras`` maps each camera to
its video feature) are paired with a render of the same joint trajectory from the same
cameras at the videos' size (intrinsics scaled with the image), both tiled by the run's
layout, with the run's prompt and the trajectory features from the run's embodiment. This is
what a trainer fine-tunes on; the renderer is the manifest's.

The pairs are read one episode at a time (:class:`TrainingPairs`): an episode's videos are
decoded and its render drawn when it is reached and let go before the next one is read, so
host memory holds one episode's pixels however many episodes the seed dataset has. What a
trainer needs before the pixels (ids, prompts, frame rates, trajectory features) comes from
the trajectories alone.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from ..camera import CameraSpec
from ..errors import AnchorDreamError
from ..generation import trajectory_features
from ..plugins import get_manager
from ..tiling import tile
from .seeds import read_seeds_report, seed_episode_numbers, seed_reader


@dataclass
class TrainingEpisode:
    """One seed episode, tiled: real frames and the render, (T, H, W, 3) uint8 each, and the
    render's robot mask (T, H, W) bool, tiled alike (what labels a robot segmenter's frames)."""

    id: str
    real: np.ndarray
    render: np.ndarray
    features: np.ndarray   # (T, 8) trajectory features (generation.features)
    prompt: str
    fps: float
    mask: np.ndarray | None = None


@dataclass
class EpisodeSummary:
    """What is known of a training episode before its frames are read."""

    id: str
    length: int
    features: np.ndarray
    prompt: str
    fps: float


def scaled_camera(camera: CameraSpec, height: int, width: int) -> CameraSpec:
    """``camera`` at another image size: intrinsics scaled with the image."""
    if (camera.height, camera.width) == (height, width):
        return camera
    sx, sy = width / camera.width, height / camera.height
    K = camera.K.copy()
    K[0] *= sx
    K[1] *= sy
    K[2] = (0, 0, 1)
    return dataclasses.replace(camera, width=width, height=height, K=K)


class TrainingPairs:
    """The run's (real, render) pairs, read one episode at a time.

    ``len()`` and :attr:`summaries` need no pixels; iterating (or :meth:`read` for some of the
    episodes) decodes an episode's videos and renders it when it is reached. Each iteration
    reads afresh, so nothing stays in memory between passes.
    """

    def __init__(self, run, feature_mode: str = "opening"):
        m = run.manifest
        self.run = run
        seeds, cleaning = read_seeds_report(run)
        self._episodes = seed_episode_numbers(run, cleaning)
        self._seeds = seeds
        self.reader = seed_reader(run)
        if not hasattr(self.reader, "read_videos"):
            raise AnchorDreamError(f"dataset_reader {m.seed.reader!r} cannot read videos; training needs the "
                                   "seed demos' real camera videos (the lerobot reader reads them)")
        fps = sorted({t.fps for t in seeds})
        if len(fps) > 1:
            raise AnchorDreamError(f"seed episodes have different frame rates {fps}; train on one rate")
        self.summaries = [EpisodeSummary(t.id, len(t), trajectory_features(t, run.embodiment, mode=feature_mode),
                                        run.prompt(t), t.fps)
                          for t in seeds]
        # the reader's checks of the camera mapping, before a trainer does (or writes) anything
        self.reader.read_videos(m.seed.path, self._episodes[:1], cameras=[c.name for c in run.cameras])

    def __len__(self) -> int:
        return len(self._seeds)

    def __iter__(self) -> Iterator[TrainingEpisode]:
        return self.read(range(len(self)))

    def read(self, indices: Iterable[int]) -> Iterator[TrainingEpisode]:
        """The episodes at ``indices`` (in that order), each read when it is reached."""
        run = self.run
        renderer = get_manager().create("renderer", run.manifest.render.renderer, run.embodiment,
                                        **run.manifest.render.params)
        try:
            for index in indices:
                yield self._pair(index, renderer)
        finally:
            renderer.close()

    def _pair(self, index: int, renderer) -> TrainingEpisode:
        # a function of its own: its locals (the decoded views, the render) are gone once it returns
        run, traj, summary = self.run, self._seeds[index], self.summaries[index]
        (views,) = self.reader.read_videos(run.manifest.seed.path, [self._episodes[index]],
                                           cameras=[c.name for c in run.cameras])
        real = [views.pop(c.name) for c in run.cameras]
        sizes = {v.shape[1:3] for v in real}
        if len(sizes) != 1:
            raise AnchorDreamError(f"episode {traj.id}: the camera videos have different sizes {sorted(sizes)}; "
                                   "the views share one frame: record (or resize) them alike")
        if len(real[0]) != len(traj):
            raise AnchorDreamError(f"episode {traj.id}: its videos have {len(real[0])} frames but its trajectory "
                                   f"{len(traj)} steps; the dataset's videos and tables disagree")
        height, width = real[0].shape[1:3]
        layout = run.layout_for(height, width)
        tiled = tile(real, layout)
        del real
        rendered = renderer.render(traj, [scaled_camera(c, height, width) for c in run.cameras])
        render = tile([rendered[c.name].rgb for c in run.cameras], layout)
        mask = tile([rendered[c.name].mask[..., None] for c in run.cameras], layout)[..., 0]
        return TrainingEpisode(traj.id, tiled, render, summary.features, summary.prompt, traj.fps, mask)


def training_pairs(run, feature_mode: str = "opening") -> TrainingPairs:
    """Every seed episode of ``run`` as a (real, render) pair, tiled alike, read as it is reached;
    its trajectory features in ``feature_mode`` (``generation.features``: the model's)."""
    return TrainingPairs(run, feature_mode)
