"""The anchored Cosmos-Predict2 transformer: the stock one plus the render and the trajectory.

The robot-only render's latents are concatenated with the noisy latents along channels, so
the patch embedding takes ``anchor_channels`` more inputs. Expanding a pretrained model, its
new weights are either a copy of the noisy-latent weights (the public AnchorDream code) or
zero (ControlNet style: the model starts out exactly as the pretrained one); a model built
from scratch (:mod:`.scratch`) keeps the constructor's random ones (``random``: a copy would
tie the two inputs' random weights together, zero would make the render's start silent).
``anchor_init`` is stored in the config so a saved model says how it was made. Trajectory
tokens from a :class:`TrajectoryEmbedder` (its feature standardisation, if any, kept in this
config as ``trajectory_feature_shift`` and ``_scale``) are appended to the text tokens;
``trajectory_length=0`` builds no embedder. ``trajectory_summary_steps`` K > 0 gives the embedder
a summary (the trajectory at K steps -> one vector, :mod:`.trajectory_embedder`) that is added to
the timestep embedding, the input of every block's adaptive norms: a second path for the
trajectory that does not share cross-attention with the text (issue 22).

``render_key_state_ghost`` records the renders a model was trained on: the renderer's
``key_state_ghost`` (:mod:`anchordream.key_state_ghost`; 0, none, for every model not trained
here), set by the trainer from its manifest, so that a run rendering otherwise is refused
before any work (:func:`.model_folder.render_problems`).

Temporal positions are native by default: diffusers' ``CosmosRotaryPosEmbed`` stretches them
by 24 / fps whenever ``fps`` is passed (diffusers issue #14768), but the released
Cosmos-Predict2 checkpoints were trained with ``rope_enable_fps_modulation=False``, so at 15
fps every temporal position would be 1.6x off what the weights know. ``rope_fps_modulation=True``
keeps diffusers' behaviour (what the stock pipeline computes). The switch lives in the config,
so sampling and training, which both call :meth:`forward` with ``fps``, get the same positions.

Channel order seen by the patch embedding: noisy latents, render latents, condition mask,
padding mask (the stock model's last two stay last).

A temporal patch (``patch_size[0] > 1``, which the released checkpoints do not use but a model
built from scratch may, to reach a whole episode in one window: p frames a token) gets one
noise level per token: diffusers' per-frame timesteps assume ``p_t = 1``, so each group of p
latent frames is given the noisiest of its levels (a group holding a clean conditioning frame
and noisy ones is noisy; the condition mask channel still says which of its frames are clean).
"""

from __future__ import annotations

import torch
from diffusers import CosmosTransformer3DModel
from diffusers.configuration_utils import register_to_config

from anchordream.errors import AnchorDreamError

from .trajectory_embedder import FEATURE_DIM, TrajectoryEmbedder

ANCHOR_INITS = ("copy", "zero", "random")
#: what expanding a pretrained model can do with the new columns (random has nothing to keep)
STOCK_ANCHOR_INITS = ("copy", "zero")


class AnchoredCosmosTransformer3DModel(CosmosTransformer3DModel):
    @register_to_config
    def __init__(
        self,
        in_channels: int = 33,
        out_channels: int = 16,
        num_attention_heads: int = 16,
        attention_head_dim: int = 128,
        num_layers: int = 28,
        mlp_ratio: float = 4.0,
        text_embed_dim: int = 1024,
        adaln_lora_dim: int = 256,
        max_size: tuple[int, int, int] = (128, 240, 240),
        patch_size: tuple[int, int, int] = (1, 2, 2),
        rope_scale: tuple[float, float, float] = (1.0, 3.0, 3.0),
        concat_padding_mask: bool = True,
        extra_pos_embed_type: str | None = None,
        anchor_channels: int = 16,
        anchor_init: str = "copy",
        trajectory_length: int = 512,
        trajectory_feature_dim: int = FEATURE_DIM,
        trajectory_feature_shift: list[float] | None = None,
        trajectory_feature_scale: list[float] | None = None,
        rope_fps_modulation: bool = False,
        trajectory_summary_steps: int = 0,
        render_key_state_ghost: float = 0.0,
        # the parent's options for Cosmos 2.5 / Transfer, accepted so configs round-trip;
        # from_stock refuses such models
        use_crossattn_projection: bool = False,
        crossattn_proj_in_channels: int = 1024,
        encoder_hidden_states_channels: int = 1024,
        controlnet_block_every_n: int | None = None,
        img_context_dim_in: int | None = None,
        img_context_num_tokens: int = 256,
        img_context_dim_out: int = 2048,
    ) -> None:
        if anchor_init not in ANCHOR_INITS:
            raise AnchorDreamError(f"anchor_init must be one of {ANCHOR_INITS}, got {anchor_init!r}")
        if not 0 <= anchor_channels < in_channels - 1:
            raise AnchorDreamError(
                f"anchor_channels={anchor_channels} does not fit in_channels={in_channels} "
                "(noisy latents + render latents + condition mask)")
        super().__init__(
            in_channels=in_channels, out_channels=out_channels, num_attention_heads=num_attention_heads,
            attention_head_dim=attention_head_dim, num_layers=num_layers, mlp_ratio=mlp_ratio,
            text_embed_dim=text_embed_dim, adaln_lora_dim=adaln_lora_dim, max_size=max_size,
            patch_size=patch_size, rope_scale=rope_scale, concat_padding_mask=concat_padding_mask,
            extra_pos_embed_type=extra_pos_embed_type, use_crossattn_projection=use_crossattn_projection,
            crossattn_proj_in_channels=crossattn_proj_in_channels,
            encoder_hidden_states_channels=encoder_hidden_states_channels,
            controlnet_block_every_n=controlnet_block_every_n, img_context_dim_in=img_context_dim_in,
            img_context_num_tokens=img_context_num_tokens, img_context_dim_out=img_context_dim_out,
        )
        # The parent's config registration overwrote ours with its own arguments only.
        self.register_to_config(anchor_channels=anchor_channels, anchor_init=anchor_init,
                                trajectory_length=trajectory_length,
                                trajectory_feature_dim=trajectory_feature_dim,
                                trajectory_feature_shift=trajectory_feature_shift,
                                trajectory_feature_scale=trajectory_feature_scale,
                                rope_fps_modulation=rope_fps_modulation,
                                trajectory_summary_steps=trajectory_summary_steps,
                                render_key_state_ghost=render_key_state_ghost)
        if trajectory_summary_steps and not trajectory_length:
            raise AnchorDreamError("a trajectory summary needs the trajectory embedder (trajectory_length > 0)")
        self.trajectory_embedder = (
            TrajectoryEmbedder(trajectory_feature_dim, trajectory_length, text_embed_dim,
                               shift=trajectory_feature_shift, scale=trajectory_feature_scale,
                               summary_steps=trajectory_summary_steps,
                               summary_dim=num_attention_heads * attention_head_dim if trajectory_summary_steps else 0)
            if trajectory_length > 0 else None)
        self._init_anchor_weights()
        self._frames_per_token = 1   # set by forward for the timestep embedding (see the module's note)
        self._summary = None         # set by forward: the trajectory summary (B, width), or None
        self.time_embed.register_forward_pre_hook(self._token_timesteps)
        self.time_embed.register_forward_hook(self._add_summary)

    def _token_timesteps(self, module, args):
        """The time embedding's pre-hook: B*F per-frame timesteps -> B*F/p per token frame."""
        p = self._frames_per_token
        if p == 1:
            return None
        hidden, timestep = args
        return hidden, timestep.reshape(-1, p).amax(1)

    def _add_summary(self, module, args, output):
        """The time embedding's hook: the trajectory summary added to the embedded timestep
        (B or B*frames rows, one summary per sample)."""
        if self._summary is None:
            return None
        temb, embedded = output
        summary = self._summary.to(embedded.dtype).repeat_interleave(embedded.shape[0] // self._summary.shape[0], 0)
        return temb, embedded + summary

    @property
    def latent_channels(self) -> int:
        return self.config.in_channels - 1 - self.config.anchor_channels

    def _anchor_columns(self) -> tuple[slice, slice]:
        """Columns of the patch embedding's weight for the noisy and the render latents."""
        per_channel = self.patch_embed.proj.in_features // (self.config.in_channels
                                                            + int(self.config.concat_padding_mask))
        lat, anc = self.latent_channels, self.config.anchor_channels
        return slice(0, lat * per_channel), slice(lat * per_channel, (lat + anc) * per_channel)

    @torch.no_grad()
    def _init_anchor_weights(self) -> None:
        noisy, anchor = self._anchor_columns()
        weight = self.patch_embed.proj.weight
        if self.config.anchor_init == "zero":
            weight[:, anchor] = 0
        elif self.config.anchor_init == "copy" and self.config.anchor_channels == self.latent_channels:
            weight[:, anchor] = weight[:, noisy]

    @classmethod
    def from_stock(cls, stock: CosmosTransformer3DModel, *, anchor_init: str = "copy",
                   trajectory_length: int = 512) -> AnchoredCosmosTransformer3DModel:
        """Expand a pretrained stock transformer; every pretrained weight is kept as is, and
        shared with ``stock`` (the caller drops it), in its dtype."""
        if anchor_init not in STOCK_ANCHOR_INITS:
            raise AnchorDreamError(f"a pretrained transformer is expanded with anchor_init one of "
                                   f"{STOCK_ANCHOR_INITS}, got {anchor_init!r}")
        cfg = stock.config
        if cfg.get("img_context_dim_in") or cfg.get("use_crossattn_projection") or cfg.get("controlnet_block_every_n"):
            raise AnchorDreamError(
                "only Cosmos-Predict2 Video2World transformers can be anchored; this one has image "
                "context, a cross-attention projection or control blocks (Cosmos 2.5 / Transfer)")
        latent = cfg.in_channels - 1
        keys = ("out_channels", "num_attention_heads", "attention_head_dim", "num_layers", "mlp_ratio",
                "text_embed_dim", "adaln_lora_dim", "max_size", "patch_size", "rope_scale",
                "concat_padding_mask", "extra_pos_embed_type")
        # Built on the meta device and given the stock model's own tensors: no random init of
        # a second full model, and host memory holds one copy of the weights, in their dtype.
        with torch.device("meta"):
            model = cls(in_channels=cfg.in_channels + latent, anchor_channels=latent, anchor_init=anchor_init,
                        trajectory_length=trajectory_length, **{k: cfg[k] for k in keys})
        state = stock.state_dict()
        old = state.pop("patch_embed.proj.weight")
        noisy, anchor = model._anchor_columns()
        new = old.new_zeros(model.patch_embed.proj.weight.shape)
        new[:, noisy] = old[:, noisy]
        new[:, anchor.stop:] = old[:, noisy.stop:]   # condition mask, padding mask
        if anchor_init == "copy":
            new[:, anchor] = old[:, noisy]
        state["patch_embed.proj.weight"] = new
        if model.trajectory_embedder is not None:
            # zero, as a new embedder starts (trajectory_embedder.py)
            state.update({f"trajectory_embedder.{k}": old.new_zeros(v.shape)
                          for k, v in model.trajectory_embedder.state_dict().items()})
        expected, given = set(model.state_dict()), set(state)
        if expected != given:
            raise AnchorDreamError(f"stock transformer does not match: missing {sorted(expected - given)}, "
                                   f"unexpected {sorted(given - expected)}")
        model.load_state_dict(state, assign=True)
        return model.eval()

    def forward(self, hidden_states: torch.Tensor, timestep: torch.Tensor,
                encoder_hidden_states: torch.Tensor, anchor_latents: torch.Tensor | None = None,
                trajectory: torch.Tensor | None = None, trajectory_mask: torch.Tensor | None = None,
                fps: int | None = None, **kwargs):
        """``anchor_latents`` (B, anchor_channels, T, H, W): the render's normalised latents;
        ``trajectory`` (B, L, feature_dim) with ``trajectory_mask`` (B, L), or None for none;
        ``fps`` stretches the temporal positions only with ``rope_fps_modulation``."""
        if self.config.anchor_channels:
            if anchor_latents is None:
                raise AnchorDreamError("this anchored transformer needs the render's latents (anchor_latents)")
            hidden_states = torch.cat([hidden_states, anchor_latents.to(hidden_states.dtype)], dim=1)
        if trajectory is not None:
            if self.trajectory_embedder is None:
                raise AnchorDreamError("this transformer has no trajectory embedder (trajectory_length=0); "
                                       "generate without a trajectory")
            tokens = self.trajectory_embedder(trajectory, trajectory_mask).to(encoder_hidden_states.dtype)
            encoder_hidden_states = torch.cat([encoder_hidden_states, tokens], dim=1)
            self._summary = self.trajectory_embedder.summarise(trajectory, trajectory_mask)
        try:
            return self._forward(hidden_states, timestep, encoder_hidden_states, fps, **kwargs)
        finally:
            self._summary = None

    def _forward(self, hidden_states, timestep, encoder_hidden_states, fps, **kwargs):
        # the parent's rotary embedding takes fps=None as unscaled positions
        fps = fps if self.config.rope_fps_modulation else None
        p_t = self.config.patch_size[0]
        if hidden_states.shape[2] % p_t:
            raise AnchorDreamError(f"{hidden_states.shape[2]} latent frames do not split into this transformer's "
                                   f"temporal patches of {p_t}; give windows of a multiple of {p_t} latent frames")
        if p_t == 1 or timestep.ndim != 5:
            return super().forward(hidden_states, timestep, encoder_hidden_states, fps=fps, **kwargs)
        self._frames_per_token = p_t
        try:
            return super().forward(hidden_states, timestep, encoder_hidden_states, fps=fps, **kwargs)
        finally:
            self._frames_per_token = 1
