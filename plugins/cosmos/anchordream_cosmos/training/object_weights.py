"""Where the scene's objects are, on the latent grid: the loss weight ``train.params.object_weight`` puts there.

A model trained from scratch on a few dozen demos learns the table and the robot long before
the object the task is about: robosuite Lift's cube is about 0.4% of a 96x96 frame, so its
latents weigh 0.4% of Cosmos' loss (a mean over every latent element). With ``object_weight``
w > 0 the latent positions that show an object weigh 1 + w.

An object is what is neither the scene's background nor the robot, found in pixels:

- the background is the per-pixel median of up to :data:`BACKGROUND_FRAMES` frames drawn evenly
  from every training episode: where the objects stand differs from demo to demo, so the median
  of each pixel is the empty scene (and the robot where it rests in most frames);
- a pixel shows an object where its RMS difference from the background over the colour channels
  is above ``object_threshold`` grey levels, outside the robot (the render's mask, :data:`WIDEN`
  pixels wider, so the robot's antialiased edges do not count; wider would hide an object held
  in the gripper);
- a latent position is an object's where any of its pixels is (max-pooled by the VAE's spatial
  factor; in time, a latent frame covers the first frame alone and then each group of
  ``temporal`` frames, as the Wan and Cosmos VAEs group them).

The masks are kept per episode frame (bool, on the latent grid) and cut into the window a step
draws, padded with the last frame as the frames are (:func:`anchordream.generation.pad_frames`).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from anchordream.errors import AnchorDreamError
from anchordream.generation import pad_frames

#: most frames the background median is taken over
BACKGROUND_FRAMES = 512
#: pixels the robot's mask is widened by
WIDEN = 1


class ObjectMasks:
    """Per episode, (T, h, w) bool masks of the latent positions that show an object."""

    def __init__(self, encoder, episodes, infos, threshold: float, spatial: int, temporal: int):
        from .window_latents import read_episodes

        self.spatial, self.temporal = spatial, temporal
        every = max(1, -(-sum(i.length for i in infos) // BACKGROUND_FRAMES))
        sample, shapes = [], []
        for episode, info in zip(read_episodes(episodes, range(len(infos))), infos):
            shape = encoder.model_shape(episode, info)
            shapes.append(shape)
            sample.append(encoder.model_frames(episode, shape)[0][::every].copy())
        if len(set(shapes)) > 1:
            raise AnchorDreamError(f"the seed videos differ in size ({sorted(set(shapes))}); record (or resize) "
                                   "every episode alike")
        self.background = np.median(np.concatenate(sample), axis=0).astype(np.float32)
        self.masks = []
        for episode, info, shape in zip(read_episodes(episodes, range(len(infos))), infos, shapes):
            if episode.mask is None:
                raise AnchorDreamError(f"episode {info.id} has no robot mask from its render; object_weight needs "
                                       "one (render with the project's renderers), or set object_weight 0")
            real = encoder.model_frames(episode, shape)[0]
            self.masks.append(self.latent_masks(real, _resized_mask(episode.mask, shape), threshold))

    def pixel_masks(self, real: np.ndarray, robot: np.ndarray, threshold: float) -> np.ndarray:
        """(T, H, W) bool: pixels off the background by more than ``threshold`` grey levels
        (RMS over the channels), outside the robot's mask widened by :data:`WIDEN` pixels."""
        difference = np.sqrt(((real.astype(np.float32) - self.background) ** 2).mean(axis=-1))
        wide = F.max_pool2d(torch.from_numpy(robot).float()[:, None], 2 * WIDEN + 1, stride=1,
                            padding=WIDEN)[:, 0].numpy() > 0
        return (difference > threshold) & ~wide

    def latent_masks(self, real: np.ndarray, robot: np.ndarray, threshold: float) -> np.ndarray:
        """(T, h, w) bool on the latent grid, per frame (windows group them in time)."""
        pixels = torch.from_numpy(self.pixel_masks(real, robot, threshold)).float()[:, None]
        return F.max_pool2d(pixels, self.spatial)[:, 0].numpy() > 0

    def window(self, index: int, start: int, length: int) -> torch.Tensor:
        """(1, 1, f, h, w) float mask of the window of ``length`` frames at ``start``."""
        frames = pad_frames(self.masks[index][start:], length)
        groups = [frames[:1]] + [frames[i:i + self.temporal] for i in range(1, length, self.temporal)]
        grid = np.stack([g.any(axis=0) for g in groups])
        return torch.from_numpy(grid).float()[None, None]


def _resized_mask(mask: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    if mask.shape[1:3] == tuple(shape):
        return np.asarray(mask, dtype=bool)
    resized = F.interpolate(torch.from_numpy(np.asarray(mask)).float()[:, None], size=shape, mode="nearest")
    return resized[:, 0].numpy() > 0.5
