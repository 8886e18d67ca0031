"""Cosmos-Predict2's Video2World training objective, in the parametrisation of our sampler.

Sources (read, not copied): nvidia-cosmos/cosmos-predict2 ``cosmos_predict2/models/video2world_model.py``
(``draw_training_sigma_and_epsilon``, ``get_per_sigma_loss_weights``, ``training_step``),
``cosmos_predict2/pipelines/video2world.py`` (``denoise``), ``cosmos_predict2/module/denoiser_scaling.py``
(``RectifiedFlowScaling``), ``configs/base/config_video2world.py``; and the AnchorDream fork
Jay-Ye/AnchorDream, whose config sets ``state_t=48`` and 0 to 2 conditioning latent frames.

Noise levels. Cosmos draws ``log sigma ~ N(p_mean, p_std)`` with ``p_mean=0``, ``p_std=1``
(the EDMSDE of its first Video2World config, whose ``sigma_min=0.0002`` and ``sigma_max=80``
never clip a draw; its scheduler's ``sample_sigma`` draws the same since). With
``adjust_video_noise`` it multiplies every video sample's sigma by ``sqrt(state_t)``, the
number of latent frames of its training clips (here: of the training window), one sigma for
all frames of a sample; for 48 latent frames the median becomes ``sqrt(48) = 6.93``, i.e.
``t = 0.87``. A ``high_sigma_ratio`` share of samples then get sigma log-uniform in
``[200, 100000]`` instead.

Our sampler (:mod:`anchordream_cosmos.pipeline`, Cosmos' ``RectifiedFlowScaling``): a latent
``x = x0 + sigma * eps`` enters the transformer as ``(1 - t) x = (1 - t) x0 + t eps`` at timestep
``t = sigma / (1 + sigma)``, and the denoised estimate is ``D = (1 - t) x - t F``. So

    D - x0 = (1 - t) x0 + t eps - t F - x0 = -t (F - v),   v = eps - x0,

the transformer predicts the flow velocity ``v`` and ``|D - x0|^2 = t^2 |F - v|^2``. Cosmos'
loss is ``loss_scale * mean(w(sigma) |D - x0|^2)``, the mean over every latent element of the
batch; on the conditioning frames ``D`` is replaced by the clean latent, so they count in the
mean with zero error. In velocity terms the weight is ``lambda(sigma) = t^2 w(sigma)``:

- EDM, ``w = (sigma^2 + sigma_data^2) / (sigma sigma_data)^2`` (AnchorDream; Cosmos-Predict2's
  first release): ``lambda = (sigma^2 + sigma_data^2) / (sigma_data^2 (1 + sigma)^2)``; with
  ``sigma_data = 1``, ``lambda = t^2 + (1 - t)^2``: 1 at both ends, 1/2 at ``sigma = 1``.
- uniform, ``w = (1 + sigma)^2 / sigma^2`` (cosmos-predict2 since August 2025): ``lambda = 1``.

The velocity form has no ``1 / sigma^2`` to overflow at small sigma. Conditioning frames enter
clean at the timestep of ``sigma_conditional = 0.0001``, as at sampling, with the same
indicator and condition mask.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

from ..train_params import TrainParams

if TYPE_CHECKING:
    from .batches import Batch

#: the sampler's timestep for clean conditioning frames (Cosmos' sigma_conditional, denoise_window's default)
SIGMA_CONDITIONING = 0.0001
#: Cosmos-Predict2's high-sigma strategy LOGUNIFORM200_100000
HIGH_SIGMA_RANGE = (200.0, 100000.0)


def sample_sigma(params: TrainParams, latent_frames: int, count: int, generator: torch.Generator) -> torch.Tensor:
    """``count`` training noise levels (float64) for windows of ``latent_frames`` latent frames."""
    sigma = (params.log_sigma_mean + params.log_sigma_std * torch.randn(count, generator=generator,
                                                                          dtype=torch.float64)).exp()
    if params.adjust_video_noise:
        sigma = sigma * math.sqrt(latent_frames)
    low, high = (math.log(v) for v in HIGH_SIGMA_RANGE)
    replaced = torch.rand(count, generator=generator, dtype=torch.float64) < params.high_sigma_ratio
    log_uniform = low + (high - low) * torch.rand(count, generator=generator, dtype=torch.float64)
    return torch.where(replaced, log_uniform.exp(), sigma)


def velocity_weight(sigma: torch.Tensor, weighting: str, sigma_data: float = 1.0) -> torch.Tensor:
    """``lambda(sigma)``: Cosmos' per-sigma x0 weight times ``t^2``, the weight of the velocity error."""
    if weighting == "uniform":
        return torch.ones_like(sigma)
    return (sigma ** 2 + sigma_data ** 2) / (sigma_data ** 2 * (1 + sigma) ** 2)


def denoising_loss(velocity: torch.Tensor, x0: torch.Tensor, noise: torch.Tensor, sigma: torch.Tensor,
                   indicator: torch.Tensor, params: TrainParams, sigma_data: float = 1.0,
                   objects: torch.Tensor | None = None) -> torch.Tensor:
    """Cosmos' scaled, weighted mean over all latent elements; conditioning frames (indicator 1)
    score zero; with ``objects`` (B, 1, f, h, w) in [0, 1], those positions weigh
    ``1 + params.object_weight``."""
    weight = velocity_weight(sigma, params.loss_weighting, sigma_data).to(velocity.dtype).view(-1, 1, 1, 1, 1)
    error = squared_error(velocity, x0, noise, indicator)
    if objects is not None:
        error = error * (1 + params.object_weight * objects.to(error.dtype))
    return params.loss_scale * (weight * error).mean()


def squared_error(velocity: torch.Tensor, x0: torch.Tensor, noise: torch.Tensor,
                  indicator: torch.Tensor) -> torch.Tensor:
    """Per element: the velocity's squared error against ``eps - x0``, zero on conditioning frames."""
    return (velocity - (noise - x0)) ** 2 * (1 - indicator)


def velocity_loss(trainer, batch: Batch) -> torch.Tensor:
    """The objective on one batch: the transformer's velocity against ``eps - x0`` at the batch's sigmas."""
    return denoising_loss(*predicted_velocity(trainer, batch), trainer.settings.params, trainer.pipe.sigma_data,
                          batch.objects.to(trainer.device) if batch.objects is not None else None)


def predicted_velocity(trainer, batch: Batch) -> tuple[torch.Tensor, ...]:
    """The transformer's velocity on ``batch`` and what the loss compares it with: ``(velocity,
    x0, noise, sigma, indicator)``, the first five arguments of :func:`denoising_loss`."""
    device = trainer.device
    x0 = batch.x0.to(device)
    anchor = batch.anchor.to(device) if batch.anchor is not None else None
    noise = batch.noise.to(device)
    b, _, frames, h, w = x0.shape
    sigma = batch.sigma.to(device)
    t = (sigma / (1 + sigma)).float().view(b, 1, 1, 1, 1)
    noisy = (1 - t) * x0 + t * noise                      # (x0 + sigma eps) * c_in
    indicator = torch.zeros(b, 1, frames, 1, 1, device=device)
    for i, k in enumerate(batch.condition_latent_frames):
        indicator[i, :, :k] = 1
    t_cond = SIGMA_CONDITIONING / (SIGMA_CONDITIONING + 1)
    x = indicator * x0 + (1 - indicator) * noisy
    timestep = indicator * t_cond + (1 - indicator) * t.expand(b, 1, frames, 1, 1)
    condition_mask = indicator.expand(b, 1, frames, h, w)
    padding_mask = x0.new_zeros(1, 1, *batch.frame_size)
    trajectory = batch.trajectory.to(device) if batch.trajectory is not None else None
    trajectory_mask = batch.trajectory_mask.to(device) if batch.trajectory_mask is not None else None
    with torch.autocast(device.type, dtype=torch.bfloat16,
                        enabled=trainer.settings.params.mixed_precision == "bf16"):
        velocity = trainer.model(   # the transformer as accelerate wrapped it (DDP, FSDP) or itself
            hidden_states=x, timestep=timestep, encoder_hidden_states=batch.prompt_embeds.to(device),
            anchor_latents=anchor, trajectory=trajectory, trajectory_mask=trajectory_mask,
            fps=batch.fps, condition_mask=condition_mask, padding_mask=padding_mask,
            return_dict=False)[0].float()
    return velocity, x0, noise, sigma, indicator
