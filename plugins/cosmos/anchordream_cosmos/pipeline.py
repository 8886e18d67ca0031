"""One window of Cosmos-Predict2 Video2World sampling, anchored on the render and trajectory.

Built on diffusers' ``Cosmos2VideoToWorldPipeline``: prompt encoding, latent preparation
(conditioning frames padded with their last frame, VAE-encoded, condition indicator and
masks) and the sampler's preconditioning are the stock pipeline's own, step for step, so
that with the anchor inputs off (and the transformer's ``rope_fps_modulation`` on, the stock
positions) the result equals the stock pipeline's. Added: the render's
latents go in beside the noisy latents, trajectory tokens beside the text tokens, and a
first window may have no conditioning frames at all.

The safety checker is the stock pipeline's too, applied where it applies it: the prompt before
sampling (:meth:`check_prompt`), the decoded uint8 frames after (``check_video_safety``, which
returns them, faces blurred, or None to block them). A ``safety_checker`` of None checks nothing.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from diffusers import Cosmos2VideoToWorldPipeline, FlowMatchEulerDiscreteScheduler
from diffusers.pipelines.cosmos.pipeline_cosmos2_video2world import retrieve_timesteps
from diffusers.pipelines.pipeline_utils import DiffusionPipeline
from diffusers.utils.torch_utils import randn_tensor
from diffusers.video_processor import VideoProcessor

from anchordream.errors import AnchorDreamError

from .model_folder import vae_scale_factors
from .transformer import AnchoredCosmosTransformer3DModel


class AnchoredVideo2WorldPipeline(Cosmos2VideoToWorldPipeline):
    # The safety checker is an attribute, not a component: it is not saved with the model, and
    # it moves to the device only while it checks, as the stock pipeline moves it.
    _optional_components = []

    def __init__(self, text_encoder, tokenizer, transformer: AnchoredCosmosTransformer3DModel, vae,
                 scheduler: FlowMatchEulerDiscreteScheduler):
        DiffusionPipeline.__init__(self)
        self.register_modules(vae=vae, text_encoder=text_encoder, tokenizer=tokenizer,
                              transformer=transformer, scheduler=scheduler)
        self.safety_checker = None   # the backbone's choice, given before it generates
        # the Wan VAE's factors or a patch autoencoder's, as model_folder reads them from the config
        self.vae_scale_factor_spatial, self.vae_scale_factor_temporal = vae_scale_factors(self.vae.config)
        self.video_processor = VideoProcessor(vae_scale_factor=self.vae_scale_factor_spatial)
        # Cosmos-Predict2's EDM sigma range, as the stock pipeline sets it.
        self.sigma_max, self.sigma_min, self.sigma_data = 80.0, 0.002, 1.0
        self.final_sigmas_type = "sigma_min"
        self.scheduler.register_to_config(sigma_max=self.sigma_max, sigma_min=self.sigma_min,
                                          sigma_data=self.sigma_data,
                                          final_sigmas_type=self.final_sigmas_type)

    def check_prompt(self, prompt: str) -> None:
        """Refuse a prompt the safety checker judges unsafe."""
        if self.safety_checker is None:
            return
        self.safety_checker.to(self._execution_device)
        safe = self.safety_checker.check_text_safety(prompt)
        self.safety_checker.to("cpu")
        if not safe:
            raise AnchorDreamError(f"the Cosmos guardrail judged the prompt {prompt!r} unsafe; change the prompt")

    def check_video(self, frames: np.ndarray) -> np.ndarray:
        """The frames (F, H, W, 3) uint8 as the safety checker returns them; an error if it blocks them."""
        self.safety_checker.to(self._execution_device)
        checked = self.safety_checker.check_video_safety(frames)
        self.safety_checker.to("cpu")
        if checked is None:
            raise AnchorDreamError("the Cosmos guardrail judged a generated video unsafe and blocked it; "
                                   "change the prompt or the seed")
        return np.asarray(checked, dtype=np.uint8)

    def _latent_stats(self, device, dtype) -> tuple[torch.Tensor, torch.Tensor]:
        z = self.vae.config.z_dim
        mean = torch.tensor(self.vae.config.latents_mean).view(1, z, 1, 1, 1).to(device, dtype)
        std = torch.tensor(self.vae.config.latents_std).view(1, z, 1, 1, 1).to(device, dtype)
        return mean, std

    def encode_render(self, render: torch.Tensor) -> torch.Tensor:
        """Normalised latents of the render (1, 3, F, H, W) in [-1, 1]; the posterior mean, so
        the anchor does not consume the sampling generator."""
        device = self._execution_device
        latents = self.vae.encode(render.to(device, self.vae.dtype)).latent_dist.mode().float()
        mean, std = self._latent_stats(device, torch.float32)
        return (latents - mean) / std * self.scheduler.config.sigma_data

    @torch.no_grad()
    def denoise_window(
        self,
        render: torch.Tensor,
        prompt_embeds: torch.Tensor,
        negative_prompt_embeds: torch.Tensor | None,
        *,
        condition: torch.Tensor | None,
        trajectory: torch.Tensor | None = None,
        trajectory_mask: torch.Tensor | None = None,
        num_inference_steps: int = 35,
        guidance_scale: float = 7.0,
        fps: int = 16,
        generator: torch.Generator | None = None,
        sigma_conditioning: float = 0.0001,
        on_step: Callable[[], None] | None = None,
    ) -> tuple[torch.Tensor, np.ndarray]:
        """Generate one window; returns its final latents and frames (F, H, W, 3) uint8.

        ``render``: (1, 3, F, H, W) in [-1, 1], the window's robot-only render;
        ``condition``: (1, 3, c, H, W) in [-1, 1], the frames the window continues from, or
        None (nothing conditioned).
        """
        self._guidance_scale = guidance_scale
        device = self._execution_device
        transformer_dtype = self.transformer.dtype
        _, _, num_frames, height, width = render.shape

        sigmas_dtype = torch.float32 if torch.backends.mps.is_available() else torch.float64
        sigmas = torch.linspace(0, 1, num_inference_steps, dtype=sigmas_dtype)
        timesteps, num_inference_steps = retrieve_timesteps(self.scheduler, device=device, sigmas=sigmas)
        if self.scheduler.config.final_sigmas_type == "sigma_min":
            self.scheduler.sigmas[-1] = self.scheduler.sigmas[-2]

        cfg = self.do_classifier_free_guidance
        channels = self.transformer.latent_channels
        if condition is not None:
            latents, cond_latents, cond_ind, uncond_ind, cond_mask, uncond_mask = self.prepare_latents(
                condition.to(device=device, dtype=self.vae.dtype), 1, channels, height, width, num_frames,
                cfg, torch.float32, device, generator)
        else:
            latent_frames = (num_frames - 1) // self.vae_scale_factor_temporal + 1
            shape = (1, channels, latent_frames, height // self.vae_scale_factor_spatial,
                     width // self.vae_scale_factor_spatial)
            latents = randn_tensor(shape, generator=generator, device=device, dtype=torch.float32)
            latents = latents * self.scheduler.config.sigma_max
            cond_latents = torch.zeros_like(latents)
            cond_ind = uncond_ind = latents.new_zeros(1, 1, latent_frames, 1, 1)
            cond_mask = uncond_mask = latents.new_zeros(1, 1, *shape[2:])
        anchor = self.encode_render(render).to(transformer_dtype) if self.transformer.config.anchor_channels else None
        if trajectory is not None:
            trajectory = trajectory.to(device, transformer_dtype)
            trajectory_mask = trajectory_mask.to(device, transformer_dtype)

        cond_mask = cond_mask.to(transformer_dtype)
        uncond_mask = uncond_mask.to(transformer_dtype) if cfg else None
        padding_mask = latents.new_zeros(1, 1, height, width, dtype=transformer_dtype)
        t_conditioning = torch.tensor(sigma_conditioning, dtype=torch.float32, device=device)
        t_conditioning = t_conditioning / (t_conditioning + 1)

        def predict(indicator, mask, embeds, latents, c_in, c_skip, c_out, timestep):
            x = indicator * cond_latents + (1 - indicator) * (latents * c_in)
            t = (indicator * t_conditioning + (1 - indicator) * timestep).to(transformer_dtype)
            out = self.transformer(
                hidden_states=x.to(transformer_dtype), timestep=t, encoder_hidden_states=embeds,
                anchor_latents=anchor, trajectory=trajectory, trajectory_mask=trajectory_mask,
                fps=fps, condition_mask=mask, padding_mask=padding_mask, return_dict=False)[0]
            out = (c_skip * latents + c_out * out.float()).to(transformer_dtype)
            return indicator * cond_latents + (1 - indicator) * out

        for i, t in enumerate(timesteps):
            sigma = self.scheduler.sigmas[i]
            current_t = sigma / (sigma + 1)
            c_in = c_skip = 1 - current_t
            c_out = -current_t
            timestep = current_t.view(1, 1, 1, 1, 1).expand(latents.size(0), -1, latents.size(2), -1, -1)
            pred = predict(cond_ind, cond_mask, prompt_embeds, latents, c_in, c_skip, c_out, timestep)
            if cfg:
                uncond = predict(uncond_ind, uncond_mask, negative_prompt_embeds, latents,
                                 c_in, c_skip, c_out, timestep)
                pred = pred + self.guidance_scale * (pred - uncond)
            latents = self.scheduler.step((latents - pred) / sigma, t, latents, return_dict=False)[0]
            if on_step is not None:
                on_step()

        mean, std = self._latent_stats(latents.device, latents.dtype)
        video = self.vae.decode((latents * std / self.scheduler.config.sigma_data + mean).to(self.vae.dtype),
                                return_dict=False)[0]
        frames = self.video_processor.postprocess_video(video, output_type="np")[0]
        self.maybe_free_model_hooks()
        # the stock pipeline's quantisation (its safety-checker round trip), kept identical
        frames = (frames * 255).astype(np.uint8)
        return latents, frames if self.safety_checker is None else self.check_video(frames)
