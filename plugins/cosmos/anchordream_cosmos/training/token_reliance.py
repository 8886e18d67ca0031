"""What a model's trajectory tokens carry: its loss with each sample's own tokens against another's.

The samples are the generation's first window (start 0, no clean conditioning frame), the one
case where nothing but the render's future and the tokens can place the scene. Each batch is
denoised twice, with the same latents, render, noise and sigma: once with every sample's own
trajectory, once with the next seed episode's (as its own first window would show it). A model
that ignores its tokens scores the same both ways, to the bit; the paired difference, over many
batches, says how much of the first window's loss the tokens explain. It takes forward passes only, a few minutes on a CPU where generating the same
question's videos takes most of an hour, and it reads the training seeds: a model that does
not use its tokens there will not use them on held-out trajectories.

With object masks (``train.params.object_weight``), the same two losses are also taken on the
objects' latent positions alone (their mean weighted error there): where a model reads the
trajectory to place the cube, another trajectory costs most there; a share no larger than the
whole window's says the tokens carry something else.
"""

from __future__ import annotations

import numpy as np
import torch

from anchordream.errors import AnchorDreamError
from anchordream.generation import Window

from .batches import trajectory_tokens
from .objective import denoising_loss, predicted_velocity, squared_error, velocity_weight

#: batches drawn from steps no training run of a few thousand steps reaches
FIRST_STEP = 1_000_000


def token_reliance(trainer, batches: int, first_step: int = FIRST_STEP) -> dict:
    """Losses of ``batches`` first-window batches with own and with the next episode's trajectories.

    Returns ``own`` and ``other`` (per-batch losses), ``difference`` (their mean difference,
    other minus own), its bootstrap 95% interval ``low``/``high``, ``relative`` (over the mean
    own loss) and ``worse`` (batches whose loss rose with another's tokens)."""
    if trainer.transformer.trajectory_embedder is None or not trainer.backbone.uses_trajectory:
        raise AnchorDreamError("this model takes no trajectory tokens: there is nothing to swap")
    if len(trainer.episodes) < 2:
        raise AnchorDreamError("swapping tokens needs 2 or more seed episodes; add seeds")
    saved = trainer.settings.params
    trainer.settings.params = saved.model_copy(update={"first_window_share": 1.0, "text_dropout": 0.0,
                                                       "trajectory_dropout": 0.0})
    trainer.model.eval()
    first = Window(0, 0, trainer.settings.window, 0)
    order = {ep.id: i for i, ep in enumerate(trainer.episodes)}
    own, other = [], []   # per batch: (loss, error on the objects' positions or None)
    try:
        for step in range(first_step, first_step + batches):
            batch = trainer.sample_batch(step)
            with torch.no_grad():
                own.append(_losses(trainer, batch))
                others = [trainer.episodes[(order[id] + 1) % len(order)] for id in batch.episodes]
                tokens = [trajectory_tokens(trainer, ep, first) for ep in others]
                batch.trajectory = torch.stack([torch.from_numpy(t) for t, _ in tokens])
                batch.trajectory_mask = torch.stack([torch.from_numpy(m) for _, m in tokens])
                other.append(_losses(trainer, batch))
    finally:
        trainer.settings.params = saved
    figures = {"batches": batches, **_paired([o[0] for o in own], [o[0] for o in other])}
    if own[0][1] is not None:
        figures["objects"] = _paired([o[1] for o in own], [o[1] for o in other])
    return figures


def _losses(trainer, batch) -> tuple[float, float | None]:
    """The batch's loss as trained, and its weighted squared error averaged over the objects'
    latent positions alone (None without object masks)."""
    velocity, x0, noise, sigma, indicator = predicted = predicted_velocity(trainer, batch)
    params = trainer.settings.params
    objects = batch.objects.to(trainer.device) if batch.objects is not None else None
    loss = float(denoising_loss(*predicted, params, trainer.pipe.sigma_data, objects))
    if objects is None:
        return loss, None
    weight = velocity_weight(sigma, params.loss_weighting, trainer.pipe.sigma_data).view(-1, 1, 1, 1, 1)
    error = weight * squared_error(velocity, x0, noise, indicator)
    where = (objects * (1 - indicator)).expand_as(error)
    return loss, float(params.loss_scale * (error * where).sum() / where.sum().clamp(min=1e-8))


def _paired(own: list[float], other: list[float]) -> dict:
    own, other = np.asarray(own), np.asarray(other)
    difference = other - own
    means = np.random.default_rng(0).choice(difference, (2000, len(difference))).mean(1)
    return {"own": own.tolist(), "other": other.tolist(), "difference": float(difference.mean()),
            "low": float(np.percentile(means, 2.5)), "high": float(np.percentile(means, 97.5)),
            "relative": float(difference.mean() / own.mean()), "worse": int((difference > 0).sum())}
