"""The batch of a step: episodes, windows, conditioning, dropout, noise and noise levels, from (seed, step, sample).

Each sample of a step's global batch draws everything random about it from
``(seed, step, sample index)`` and nothing else, so a run resumed from a checkpoint sees
exactly the batches of a run that never stopped, and a global batch split over processes
(each drawing its own samples, :attr:`CosmosTrainer.samples`) holds exactly the samples one
process drawing them all would. A window starts at a multiple of ``window_stride``; its
latents come from ``trainer.windows`` (:mod:`.window_latents`: the latent cache, or the VAE at
each step). Each sample conditions on a count of latent frames uniform in
``[min, max]_condition_latent_frames`` (Cosmos' randint), except the ``first_window_share`` of
samples drawn as the generation's first window (start 0, no conditioning; with the share at 0
no draw is made, so the batches are those of runs made before it); a dropped prompt becomes the
empty prompt's embedding (or zeros), a dropped trajectory an all-padding one (zero features, mask
0); sigmas follow :func:`.objective.sample_sigma`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from anchordream.generation import Window, in_window_flag

from ..trajectory_embedder import fixed_length
from .objective import sample_sigma
from .window_latents import window_starts


@dataclass
class Batch:
    """Everything one optimisation step needs (of this process's samples), drawn from (seed, step, sample)."""

    x0: torch.Tensor              # (B, C, f, h, w) normalised latents of the real windows
    anchor: torch.Tensor | None   # (B, C, f, h, w) those of the renders; None for an unanchored model
    frame_size: tuple[int, int]   # (H, W) of the frames
    prompt_embeds: torch.Tensor   # (B, L, D)
    trajectory: torch.Tensor | None
    trajectory_mask: torch.Tensor | None
    noise: torch.Tensor           # (B, C, f, h, w)
    sigma: torch.Tensor           # (B,) EDM noise levels, float64
    condition_latent_frames: list[int]
    fps: int
    episodes: list[str]
    starts: list[int]             # each window's first frame in its episode
    objects: torch.Tensor | None = None   # (B, 1, f, h, w) where the objects are (train.params.object_weight)


def sample_batch(trainer, step: int) -> Batch:
    """This process's samples (``trainer.samples`` of the global batch) of ``step``."""
    s = trainer.settings
    p = s.params
    reals, renders, trajs, masks, cond, embeds, ids, noises, sigmas, objects = [], [], [], [], [], [], [], [], [], []
    window_firsts = []
    for sample in trainer.samples:
        rng = np.random.default_rng([p.seed, step, sample])
        index = int(rng.integers(len(trainer.episodes)))
        ep = trainer.episodes[index]
        total = ep.length
        starts = window_starts(total, s.window, p.window_stride)
        start = starts[int(rng.integers(len(starts)))]
        # the start and the count below are drawn either way, so each later draw stays where it was
        first_window = p.first_window_share > 0 and rng.random() < p.first_window_share
        if first_window:
            start = 0
        window = Window(0, start, start + s.window, 0)
        window_firsts.append(start)
        real, render = trainer.windows.latents(index, start)
        reals.append(real)
        renders.append(render)
        if trainer.objects is not None:
            objects.append(trainer.objects.window(index, start, s.window))
        drawn = int(rng.integers(p.min_condition_latent_frames, p.max_condition_latent_frames + 1))
        cond.append(0 if first_window else drawn)
        embeds.append(_dropped_prompt(trainer) if rng.random() < p.text_dropout else trainer.embeds[ep.prompt])
        ids.append(ep.id)
        dropped_trajectory = rng.random() < p.trajectory_dropout
        if trainer.backbone.uses_trajectory:
            traj, mask = trajectory_tokens(trainer, ep, window)
            if dropped_trajectory:
                traj, mask = np.zeros_like(traj), np.zeros_like(mask)
            trajs.append(torch.from_numpy(traj))
            masks.append(torch.from_numpy(mask))
        generator = torch.Generator().manual_seed(int(rng.integers(2 ** 62)))
        noises.append(torch.randn((1, trainer.transformer.latent_channels, *real.shape[-3:]), generator=generator))
        sigmas.append(sample_sigma(p, real.shape[-3], 1, generator))
    x0 = torch.cat(reals)
    height, width = x0.shape[-2:]
    scale = trainer.pipe.vae_scale_factor_spatial
    return Batch(
        x0=x0, anchor=None if renders[0] is None else torch.cat(renders),
        frame_size=(height * scale, width * scale), prompt_embeds=torch.cat(embeds),
        trajectory=torch.stack(trajs) if trajs else None,
        trajectory_mask=torch.stack(masks) if masks else None,
        noise=torch.cat(noises), sigma=torch.cat(sigmas), condition_latent_frames=cond,
        fps=int(round(trainer.episodes[0].fps)), episodes=ids, starts=window_firsts,
        objects=torch.cat(objects) if objects else None)


def trajectory_tokens(trainer, episode, window: Window) -> tuple[np.ndarray, np.ndarray]:
    """The embedder's input for ``episode`` seen from ``window``: its features and the in-window
    flag, padded or resampled to the transformer's trajectory length, and the mask."""
    flagged = np.concatenate([episode.features, in_window_flag(episode.length, window)[:, None]], axis=1)
    return fixed_length(flagged, trainer.transformer.config.trajectory_length)


def _dropped_prompt(trainer) -> torch.Tensor:
    empty = trainer.embeds[""]
    return empty if trainer.settings.params.text_dropout_to == "empty" else torch.zeros_like(empty)
