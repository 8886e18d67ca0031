"""A linear patch autoencoder: each frame's p x p patches projected on their principal components.

What a model trained from scratch on a CPU can afford (DESIGN.md, round 3): on robosuite Lift
frames at 96x96, convolutional VAEs trained from scratch for minutes reached 20-22 dB and lost
the cube, where the PCA of 4x4x3 patches to 16 channels, fitted in under a second, gave 40 dB
and kept it. It sits behind the diffusers autoencoder contract the pipeline and the trainer
use (``encode(x).latent_dist.mode()`` / ``.sample(generator)``, ``decode(z, return_dict=False)``,
``config.z_dim``, ``latents_mean`` / ``latents_std``) and names its compression factors as
diffusers' ``AutoencoderKLCosmos`` does (``spatial_compression_ratio``,
``temporal_compression_ratio``); it encodes each frame alone, so its temporal factor is 1 and a
window of F frames has F latent frames.

A patch (C, p, p) is flattened channel first, the way :meth:`PatchAutoencoder.encode` cuts it;
the latent is ``basis @ (patch - mean)`` and the reconstruction ``basis.T @ latent + mean``
(the basis rows are orthonormal). Its posterior has no variance: ``sample`` returns the mean
(drawing, as every diffusers posterior does, from the generator it is given).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from diffusers.configuration_utils import ConfigMixin, register_to_config
from diffusers.models.autoencoders.vae import DecoderOutput, DiagonalGaussianDistribution
from diffusers.models.modeling_outputs import AutoencoderKLOutput
from diffusers.models.modeling_utils import ModelMixin
from torch import nn

from anchordream.errors import AnchorDreamError


class PatchAutoencoder(ModelMixin, ConfigMixin):
    @register_to_config
    def __init__(self, patch_size: int = 4, in_channels: int = 3, z_dim: int = 16,
                 latents_mean: list[float] | None = None, latents_std: list[float] | None = None,
                 spatial_compression_ratio: int | None = None, temporal_compression_ratio: int = 1):
        super().__init__()
        features = check_sizes(patch_size, z_dim, in_channels)
        if spatial_compression_ratio not in (None, patch_size) or temporal_compression_ratio != 1:
            raise AnchorDreamError(
                f"a patch autoencoder compresses space by its patch size ({patch_size}) and time by 1, not "
                f"{spatial_compression_ratio} and {temporal_compression_ratio}")
        # recorded so that readers of the config alone (model_folder) know the factors
        self.register_to_config(spatial_compression_ratio=patch_size,
                                latents_mean=list(latents_mean or [0.0] * z_dim),
                                latents_std=list(latents_std or [1.0] * z_dim))
        self.mean = nn.Parameter(torch.zeros(features), requires_grad=False)
        self.basis = nn.Parameter(torch.eye(z_dim, features), requires_grad=False)

    def _patches(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, F, H, W) -> (B, F, H/p, W/p, C p p)."""
        p = self.config.patch_size
        b, c, f, h, w = x.shape
        if h % p or w % p:
            raise AnchorDreamError(f"frames of {h}x{w} do not split into {p}x{p} patches; give sides that "
                                   f"are multiples of {p}")
        x = x.reshape(b, c, f, h // p, p, w // p, p)
        return x.permute(0, 2, 3, 5, 1, 4, 6).reshape(b, f, h // p, w // p, c * p * p)

    def encode(self, x: torch.Tensor, return_dict: bool = True):
        """Video (B, C, F, H, W) in [-1, 1] -> a posterior over latents (B, z_dim, F, H/p, W/p)."""
        z = (self._patches(x.to(self.basis.dtype)) - self.mean) @ self.basis.T
        z = z.permute(0, 4, 1, 2, 3).contiguous()   # as a convolutional VAE gives it (safetensors needs it so)
        posterior = DiagonalGaussianDistribution(torch.cat([z, torch.zeros_like(z)], dim=1), deterministic=True)
        return AutoencoderKLOutput(latent_dist=posterior) if return_dict else (posterior,)

    def decode(self, z: torch.Tensor, return_dict: bool = True):
        """Latents (B, z_dim, F, h, w) -> video (B, C, F, h p, w p), clamped to [-1, 1]."""
        p, c = self.config.patch_size, self.config.in_channels
        b, _, f, h, w = z.shape
        patches = z.to(self.basis.dtype).permute(0, 2, 3, 4, 1) @ self.basis + self.mean
        video = patches.reshape(b, f, h, w, c, p, p).permute(0, 4, 1, 2, 5, 3, 6).reshape(b, c, f, h * p, w * p)
        video = video.clamp(-1, 1)
        return DecoderOutput(sample=video) if return_dict else (video,)


def check_sizes(patch_size: int, z_dim: int, in_channels: int = 3) -> int:
    """The values of a patch, after checking that ``z_dim`` components of them exist."""
    features = in_channels * patch_size ** 2
    if patch_size < 1 or not 0 < z_dim <= features:
        raise AnchorDreamError(f"z_dim {z_dim} must be between 1 and the {features} values of a "
                               f"{patch_size}x{patch_size}x{in_channels} patch; lower it or raise the patch size")
    return features


#: how the fitted latents are scaled for the diffusion model (``latents_std``)
SCALES = ("global", "channel")


def fit_patch_autoencoder(frames: np.ndarray | Sequence[np.ndarray], *, patch_size: int = 4, z_dim: int = 16,
                          max_patches: int = 200_000, seed: int = 0, scale: str = "global") -> PatchAutoencoder:
    """The PCA of the patches of ``frames`` (uint8 (N, H, W, 3) arrays; sides cropped to multiples
    of ``patch_size``): its mean patch, its ``z_dim`` leading components as the basis, and the
    fitted latents' mean and std as ``latents_mean`` / ``latents_std``, which the pipeline
    normalises latents with (diffusers' Wan statistics are a pretrained VAE's).

    ``scale``: ``global`` divides every channel by one std (the latents' RMS), so the diffusion
    model sees the components as the data has them, the patch's mean brightness (channel 0, 11x
    the std of the next on robosuite Lift) far above its fine detail, and noise hides detail first,
    as in pixel space; ``channel`` whitens each channel to unit variance (what a Wan VAE's
    statistics do), which weighs a detail component's error like the brightness's: a model trained
    from scratch so (2000 steps on Lift) still erred by about one std in every channel at sigma 10,
    and one std of channel 0 is +-110 grey levels over a whole patch, so its samples were speckle."""
    check_sizes(patch_size, z_dim)
    if scale not in SCALES:
        raise AnchorDreamError(f"latent scale must be one of {SCALES}, got {scale!r}")
    stacks = [frames] if isinstance(frames, np.ndarray) else list(frames)
    patches = torch.cat([_uint8_patches(stack, patch_size) for stack in stacks])
    if len(patches) < z_dim:
        raise AnchorDreamError(f"{len(patches)} patches cannot fit {z_dim} components; give more frames")
    rng = np.random.default_rng(seed)
    if len(patches) > max_patches:
        patches = patches[torch.from_numpy(rng.choice(len(patches), max_patches, replace=False))]
    x = patches.double() / 127.5 - 1   # the [-1, 1] the video processor gives the VAE
    mean = x.mean(0)
    centred = x - mean
    eigenvalues, vectors = torch.linalg.eigh(centred.T @ centred / len(x))
    basis = vectors[:, eigenvalues.argsort(descending=True)[:z_dim]].T
    # eigh's signs are arbitrary: each component's largest entry positive, so a fit is reproducible
    largest = basis.abs().argmax(1)
    basis = basis * basis[torch.arange(z_dim), largest].sign()[:, None]
    latents = centred @ basis.T
    std = latents.std(0)
    if scale == "global":
        std = torch.full_like(std, float(latents.pow(2).mean().sqrt()))
    # a component the data never varies along (rank below z_dim) would divide by zero
    std = std.clamp_min(1e-3 * float(std.max()) + 1e-12)
    model = PatchAutoencoder(patch_size=patch_size, in_channels=patches.shape[1] // patch_size ** 2, z_dim=z_dim,
                             latents_mean=latents.mean(0).tolist(), latents_std=std.tolist())
    with torch.no_grad():
        model.mean.copy_(mean.float())
        model.basis.copy_(basis.float())
    return model.eval()


def reconstruction_psnr(autoencoder: PatchAutoencoder, frames: np.ndarray, chunk: int = 64) -> float:
    """PSNR (dB) of uint8 frames (N, H, W, 3) through encode and decode, on the decoded values
    before they are quantised (sides cropped to multiples of the patch size)."""
    p = autoencoder.config.patch_size
    frames = _cropped(np.asarray(frames), p)
    squared, count = 0.0, 0
    with torch.no_grad():
        for start in range(0, len(frames), chunk):
            real = torch.from_numpy(frames[start:start + chunk]).permute(3, 0, 1, 2)[None].float() / 127.5 - 1
            latents = autoencoder.encode(real).latent_dist.mode()
            back = autoencoder.decode(latents, return_dict=False)[0]
            squared += float(((back - real) * 127.5).double().pow(2).sum())
            count += real.numel()
    return float(10 * np.log10(255 ** 2 / max(squared / count, 1e-12)))


def _cropped(frames: np.ndarray, p: int) -> np.ndarray:
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise AnchorDreamError(f"frames must be uint8 (N, H, W, 3), got {frames.shape} {frames.dtype}")
    h, w = frames.shape[1] // p * p, frames.shape[2] // p * p
    if not h or not w:
        raise AnchorDreamError(f"frames of {frames.shape[1]}x{frames.shape[2]} are smaller than one {p}x{p} patch")
    return frames[:, :h, :w]


def _uint8_patches(frames: np.ndarray, p: int) -> torch.Tensor:
    """(N, H, W, C) uint8 -> (N H/p W/p, C p p) uint8, flattened as :meth:`PatchAutoencoder.encode` cuts."""
    frames = _cropped(np.asarray(frames), p)
    n, h, w, c = frames.shape
    x = torch.from_numpy(np.ascontiguousarray(frames)).reshape(n, h // p, p, w // p, p, c)
    return x.permute(0, 1, 3, 5, 2, 4).reshape(-1, c * p * p)
