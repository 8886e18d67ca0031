"""A Cosmos-Predict2-shaped model folder to train from scratch: random transformer, fitted autoencoder.

No Cosmos weights can be downloaded here, and the 2B would not train on a CPU anyway; what
does (DESIGN.md, round 3) is a small anchored transformer on the latents of a linear patch
autoencoder. The folder has the layout of a released checkpoint (``load_pipeline``,
``anchordream validate`` and the trainer read it as they read one): the tiny random T5 and
tokenizer of :mod:`.tiny` (a prompt is then a fixed random code the transformer learns to
read; one task has one prompt), the :class:`~.patch_autoencoder.PatchAutoencoder` given, an
:class:`~.transformer.AnchoredCosmosTransformer3DModel` as diffusers initialises it, and
Cosmos-Predict2's scheduler.

Initialisation: nothing pretrained is to be kept, so every weight is the constructor's random
one, the render's patch-embedding columns included (``anchor_init="random"``, not a copy of
random noisy-latent weights nor zero). The trajectory embedder alone starts at zero, as every
new one does (:mod:`.trajectory_embedder`): its tokens start as padding, and a zero linear
layer still learns, its gradient being the features times the tokens' gradient. Measured on a
6-block width-128 model (24x24 latents, 64 tokens, one random batch): its first gradient's norm was 0.0105 from
zero and 0.0120 from nn.Linear's random init, against 0.93 for all the other weights, so a
random start would buy nothing; and an untrained (zero) embedder may still be rebuilt for
another feature mode (``backbone.params.trajectory_features``), which a trained one may not.

Ablations: ``anchored=False`` builds no render channels (the 'no render' model: the render is
never encoded); ``trajectory_length=0`` no trajectory embedder (the 'no trajectory tokens' one).
"""

from __future__ import annotations

from pathlib import Path

from anchordream.errors import AnchorDreamError

from .patch_autoencoder import PatchAutoencoder
from .tiny import SCHEDULER, TINY_T5, tiny_tokenizer

#: RoPE at its native frequencies: Cosmos' NTK stretch (rope_scale 3 in space) is for its 720p
#: latent grids, and there are no pretrained positions to match here
ROPE_SCALE = (1.0, 1.0, 1.0)


def build_scratch_model(folder: str | Path, autoencoder: PatchAutoencoder, *, layers: int = 6, heads: int = 4,
                        head_dim: int = 32, mlp_ratio: float = 4.0, patch: tuple[int, int, int] = (1, 2, 2),
                        anchored: bool = True, trajectory_length: int = 64, trajectory_features: str = "opening",
                        standardisation: tuple[list[float], list[float]] | None = None,
                        trajectory_summary: int = 0, seed: int = 0) -> Path:
    """Write a complete model folder around ``autoencoder`` (atomically) and return it; its
    trajectory embedder takes ``trajectory_features`` (a mode of ``generation.features``),
    standardised by ``(shift, scale)`` if given (``trajectory_embedder.standardisation``), and with a
    ``trajectory_summary`` of that many steps added to the timestep embedding if above 0."""
    import torch
    from diffusers import FlowMatchEulerDiscreteScheduler
    from transformers import T5Config, T5EncoderModel

    from .loading import save_components
    from .trajectory_embedder import FEATURE_DIMS
    from .transformer import AnchoredCosmosTransformer3DModel

    if min(layers, heads, head_dim) < 1 or len(patch) != 3 or min(patch) < 1 or trajectory_length < 0:
        raise AnchorDreamError(f"layers {layers}, heads {heads}, head_dim {head_dim} and patch {list(patch)} must "
                               f"be positive (patch: 3 sides) and trajectory_length {trajectory_length} at least 0")
    if trajectory_features not in FEATURE_DIMS:
        raise AnchorDreamError(f"unknown trajectory feature mode {trajectory_features!r}; use one of "
                               f"{sorted(FEATURE_DIMS)}")
    shift, scale = standardisation if standardisation is not None else (None, None)
    z_dim = autoencoder.config.z_dim
    anchor = z_dim if anchored else 0
    width = heads * head_dim
    torch.manual_seed(seed)
    tokenizer = tiny_tokenizer()
    text_encoder = T5EncoderModel(T5Config(vocab_size=len(tokenizer), **TINY_T5)).eval()
    transformer = AnchoredCosmosTransformer3DModel(
        in_channels=z_dim + anchor + 1, out_channels=z_dim, num_attention_heads=heads, attention_head_dim=head_dim,
        num_layers=layers, mlp_ratio=mlp_ratio, text_embed_dim=TINY_T5["d_model"],
        adaln_lora_dim=max(1, width // 8),   # the 2B's ratio (256 of 2048)
        patch_size=tuple(patch), rope_scale=ROPE_SCALE, anchor_channels=anchor, anchor_init="random",
        trajectory_length=trajectory_length, trajectory_feature_dim=FEATURE_DIMS[trajectory_features],
        trajectory_feature_shift=shift, trajectory_feature_scale=scale,
        trajectory_summary_steps=trajectory_summary if trajectory_length else 0).eval()
    return save_components({"text_encoder": text_encoder, "tokenizer": tokenizer, "transformer": transformer,
                            "vae": autoencoder, "scheduler": FlowMatchEulerDiscreteScheduler(**SCHEDULER)}, folder)
