"""The cosmos trainer's parameters (the manifest's ``train.params``); light, no torch."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class TrainParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    seed: int = Field(0, description="random seed: LoRA init, windows, noise; the same seed gives the same adapter")
    checkpoint_every: int = Field(100, ge=1, description="steps between checkpoints (one is always written at the end)")
    keep_checkpoints: int = Field(2, ge=1, description="most recent checkpoints kept on disk")
    max_grad_norm: float = Field(1.0, gt=0, description="gradient clipping (global L2 norm)")
    weight_decay: float = Field(0.01, ge=0, description="AdamW weight decay")
    mixed_precision: Literal["no", "bf16"] = Field("no", description="bf16: autocast the transformer (GPU only)")
    condition_probability: float = Field(
        0.5, ge=0, le=1, description="share of samples conditioned on their first frames, as windows after "
                                     "the first are at sampling (the others have none, as a first window)")
    logit_mean: float = Field(0.0, description="mean of the logit-normal noise level t = sigma / (1 + sigma)")
    logit_std: float = Field(1.0, gt=0, description="spread of the logit-normal noise level")
