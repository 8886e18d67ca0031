"""Global trajectory conditioning: per-step features of the whole episode -> text-width tokens.

The features of every step (a mode of ``anchordream.generation.features``, then the in-window
flag) are padded or resampled to a fixed number of tokens with a mask (:func:`fixed_length`),
projected by a linear layer to the text encoder's width and appended to the T5 tokens, so
that every window sees the whole motion and where it sits in it.

Padded tokens follow one of two conventions (``padding``):
- ``zero``: masked tokens are zero, as the Cosmos pipeline pads T5 tokens;
- ``bias``: padded rows (all-zero features) go through the linear layer like the others, so
  each becomes the layer's bias. The released AnchorDream checkpoint was trained so: its
  ``TrajEmbedderVanilla`` ignores the padding mask (Jay-Ye/AnchorDream
  ``cosmos_predict2/models/traj_video2world_dit.py``).

A new embedder starts at zero (weight and bias), so until trained every token it emits is
such a padding token: a model never trained with trajectory tokens sees only more of the
padding it was trained with, and the embedder added to a released checkpoint at load time
is the same in every process.
A zero weight still learns: its gradient is the features times the tokens' gradient.

Standardised features (``shift``, ``scale``: one value per feature, the in-window flag's
included): a real row enters the layer as ``(features - shift) / scale``, a padded row as zero,
so padding means what it meant before. Raw features are metres and unit rotations around large
offsets (the end effector sits near x = 0.55 m), and what tells one trajectory from another (the
object's place, a few centimetres) is a small part of them; since a zero layer's gradient is the
features times the tokens' gradient, it is that part which has to grow out of the offsets.
``anchordream-cosmos-init`` sets them to the seeds' mean and spread for a model trained from
scratch; a released checkpoint's embedder has none (raw features, as it was trained).

A summary (``summary_steps`` K > 0, built only for models trained from scratch): the real rows
resampled to K evenly spaced steps, flattened and passed through a two-layer MLP to one vector of
the transformer's width (``summary_dim``), which the transformer adds to its timestep embedding,
so it reaches every block's adaptive norms (shift, scale, gate) instead of competing with the
text for cross-attention. Its last layer starts at zero (the model starts as without it), its
first at the constructor's random init: a zero first layer would leave both without gradient.
"""

from __future__ import annotations

import numpy as np
import torch
from diffusers.configuration_utils import ConfigMixin, register_to_config
from diffusers.models.modeling_utils import ModelMixin
from torch import nn

from anchordream.errors import AnchorDreamError
from anchordream.generation.features import FEATURE_MODES, QUATERNION_MODES

PADDINGS = ("zero", "bias")
#: a mode's features plus the in-window flag
FEATURE_DIMS = {mode: len(columns) + 1 for mode, columns in FEATURE_MODES.items()}
FEATURE_DIM = FEATURE_DIMS["opening"]


class TrajectoryEmbedder(ModelMixin, ConfigMixin):
    @register_to_config
    def __init__(self, feature_dim: int = FEATURE_DIM, length: int = 512, embed_dim: int = 1024,
                 padding: str = "zero", shift: list[float] | None = None, scale: list[float] | None = None,
                 summary_steps: int = 0, summary_dim: int = 0):
        super().__init__()
        if padding not in PADDINGS:
            raise AnchorDreamError(f"trajectory padding must be one of {PADDINGS}, got {padding!r}")
        check_standardisation(feature_dim, shift, scale)
        if summary_steps < 0 or (summary_steps > 0) != (summary_dim > 0):
            raise AnchorDreamError(f"a trajectory summary needs both a step count and a width above 0 (or neither), "
                                   f"got summary_steps={summary_steps}, summary_dim={summary_dim}")
        self.proj = nn.Linear(feature_dim, embed_dim)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)
        self.summary = None
        if summary_steps:
            self.summary = nn.Sequential(nn.Linear(summary_steps * feature_dim, summary_dim), nn.SiLU(),
                                         nn.Linear(summary_dim, summary_dim))
            nn.init.zeros_(self.summary[2].weight)
            nn.init.zeros_(self.summary[2].bias)

    @property
    def mode(self) -> str:
        """The feature mode this embedder's input width belongs to."""
        return feature_mode(self.config.feature_dim)

    def forward(self, features: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``features`` (B, L, feature_dim), ``mask`` (B, L) -> tokens (B, L, embed_dim)."""
        tokens = self.proj(self._standardised(features, mask))
        if self.config.padding == "bias":
            return tokens
        return tokens * mask.to(tokens.dtype).unsqueeze(-1)

    def summarise(self, features: torch.Tensor, mask: torch.Tensor) -> torch.Tensor | None:
        """The whole trajectory as one vector (B, summary_dim), or None without a summary:
        each sample's real rows (the mask's leading ones) at ``summary_steps`` evenly spaced
        steps, first and last included."""
        if self.summary is None:
            return None
        features = self._standardised(features, mask)
        steps = self.config.summary_steps
        real = mask.sum(1).clamp(min=1).to(features.dtype)                          # (B,)
        where = torch.linspace(0, 1, steps, device=features.device, dtype=features.dtype)
        index = torch.round(where[None] * (real[:, None] - 1)).long()              # (B, K)
        picked = torch.gather(features, 1, index.unsqueeze(-1).expand(-1, -1, features.shape[-1]))
        return self.summary(picked.flatten(1))

    def _standardised(self, features: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        features = features.to(self.proj.weight.dtype)
        if self.config.shift is None:
            return features
        shift, scale = (torch.tensor(v, dtype=features.dtype, device=features.device)
                        for v in (self.config.shift, self.config.scale))
        return (features - shift) / scale * mask.to(features.dtype).unsqueeze(-1)


def check_standardisation(feature_dim: int, shift, scale) -> None:
    """Both or neither, one value per feature, every scale positive."""
    if (shift is None) != (scale is None):
        raise AnchorDreamError("trajectory feature shift and scale go together; give both or neither")
    if shift is not None and (len(shift) != feature_dim or len(scale) != feature_dim or min(scale) <= 0):
        raise AnchorDreamError(f"trajectory feature shift and scale need {feature_dim} values each (scales "
                               f"positive), got {len(shift)} and {len(scale)}")


def standardisation(features: list[np.ndarray], floor: float = 0.05) -> tuple[list[float], list[float]]:
    """``shift`` and ``scale`` for an embedder from per-episode features (T, D) without the
    in-window flag: each column's mean and spread over every step, the spread at least ``floor``
    (so a nearly constant column, a rotation entry that stays near 0, is not blown up into noise;
    0.05 is 5 cm of position), then the flag's 0 and 1."""
    steps = np.concatenate([np.asarray(f, np.float64) for f in features])
    shift = steps.mean(0)
    scale = np.maximum(steps.std(0), floor)
    return [*map(float, shift), 0.0], [*map(float, scale), 1.0]


def feature_mode(feature_dim: int) -> str:
    """The feature mode whose features (and in-window flag) are ``feature_dim`` values."""
    for mode, dim in FEATURE_DIMS.items():
        if dim == feature_dim:
            return mode
    raise AnchorDreamError(f"no trajectory feature mode has {feature_dim} values (known: "
                           + ", ".join(f"{m} {d}" for m, d in FEATURE_DIMS.items()) + ")")


def set_embedder_mode(transformer, mode: str, padding: str) -> None:
    """Give ``transformer`` a trajectory embedder for ``mode`` features with ``padding``.

    A change of feature width builds a new (zero, unstandardised) embedder, whose weights the
    caller then loads; a change of padding alone keeps the weights."""
    embedder = transformer.trajectory_embedder
    if embedder.mode != mode:
        if embedder.summary is not None:
            raise AnchorDreamError(f"this model's trajectory embedder has a summary trained on {embedder.mode!r} "
                                   f"features; set backbone.params.trajectory_features to {embedder.mode!r} or auto")
        fresh = TrajectoryEmbedder(FEATURE_DIMS[mode], embedder.config.length, embedder.config.embed_dim, padding)
        transformer.trajectory_embedder = fresh.to(embedder.proj.weight.device, embedder.proj.weight.dtype)
        transformer.register_to_config(trajectory_feature_dim=FEATURE_DIMS[mode], trajectory_feature_shift=None,
                                       trajectory_feature_scale=None)
    else:
        embedder.register_to_config(padding=padding)


def fixed_length(features: np.ndarray, length: int) -> tuple[np.ndarray, np.ndarray]:
    """Pad (with zeros, mask 0) or linearly resample ``features`` (T, D) to ``length`` rows.

    Resampling keeps the first and last step; the in-window flag (last column) is resampled
    by nearest step so that it stays 0 or 1, and the quaternions of a quaternion mode
    (``features.QUATERNION_MODES``, known by the width) are renormalised.
    """
    features = np.asarray(features, dtype=np.float32)
    steps, dim = features.shape
    if steps <= length:
        out = np.zeros((length, dim), np.float32)
        out[:steps] = features
        mask = np.zeros(length, np.float32)
        mask[:steps] = 1
        return out, mask
    where = np.linspace(0, steps - 1, length)
    grid = np.arange(steps)
    out = np.stack([np.interp(where, grid, features[:, d]) for d in range(dim)], axis=1)
    out[:, -1] = features[np.rint(where).astype(int), -1]
    if any(FEATURE_DIMS[m] == dim for m in QUATERNION_MODES):
        quat = out[:, 3:7]
        out[:, 3:7] = quat / np.maximum(np.linalg.norm(quat, axis=1, keepdims=True), 1e-8)
    return out.astype(np.float32), np.ones(length, np.float32)
