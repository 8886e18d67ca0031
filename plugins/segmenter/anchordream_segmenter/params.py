"""The U-Net segmenter's parameters (``consistency.params``): its size, its training, its device."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class UNetParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    steps: int = Field(1500, ge=1, le=10_000_000, description="optimiser steps")
    batch_size: int = Field(16, ge=1, le=1024, description="frames per step")
    learning_rate: float = Field(3e-3, gt=0, description="Adam's peak rate (warmup, then cosine decay to 0)")
    width: int = Field(12, ge=2, le=256, description="channels of the network's first level (2x, 4x deeper)")
    holdout: float = Field(0.1, ge=0, lt=1, description="share of the seed episodes (the last ones) held out "
                                                        "to measure the IoU on; 0: none")
    checkpoint_every: int = Field(250, ge=1, description="steps between checkpoints (a run resumes from the latest)")
    seed: int = Field(0, description="random seed: the same seed gives the same weights")
    device: str = Field("cpu", description="torch device to train and score on (cpu, cuda, cuda:1)")
