"""What a robot segmenter learns from: the seed demos' real views, each labelled by the
render of its own trajectory.

The labels cost nothing: every seed's joint trajectory, rendered from the task's calibrated
cameras at its videos' size (:func:`~anchordream.stages.training_data.training_pairs`, the
same pairs the video model trains on), draws the robot's mask where the real robot is in its
real frames. The views are taken apart: a segmenter sees one camera's view at a time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: frames an episode gives at most (evenly spaced): memory stays bounded for long, large videos
MAX_FRAMES_PER_EPISODE = 200


@dataclass
class LabelledFrames:
    """Real views and their render's robot masks, one row per (frame, camera)."""

    frames: np.ndarray      # (N, H, W, 3) uint8
    masks: np.ndarray       # (N, H, W) bool
    episodes: np.ndarray    # (N,) index into ``ids``
    ids: list[str]          # the seed episodes' ids

    def __len__(self) -> int:
        return len(self.frames)

    def subset(self, episodes: set[int]) -> LabelledFrames:
        """The rows of the episodes at these indices (into ``ids``)."""
        keep = np.isin(self.episodes, sorted(episodes))
        return LabelledFrames(self.frames[keep], self.masks[keep], self.episodes[keep], self.ids)


def labelled_frames(run, max_per_episode: int = MAX_FRAMES_PER_EPISODE) -> LabelledFrames:
    """Every seed episode's real views, labelled by the render of its own trajectory."""
    from ..stages.training_data import training_pairs
    from ..tiling import untile

    frames, masks, episodes, ids = [], [], [], []
    for index, episode in enumerate(training_pairs(run)):
        layout = run.layout_for(episode.real.shape[1] // run.layout.rows, episode.real.shape[2] // run.layout.cols)
        picked = np.unique(np.linspace(0, len(episode.real) - 1, min(max_per_episode, len(episode.real)))
                           .round().astype(int))
        for view, mask in zip(untile(episode.real[picked], layout), untile(episode.mask[picked][..., None], layout)):
            frames.append(view)
            masks.append(mask[..., 0])
            episodes.append(np.full(len(view), index))
        ids.append(episode.id)
    return LabelledFrames(np.concatenate(frames), np.concatenate(masks), np.concatenate(episodes), ids)
