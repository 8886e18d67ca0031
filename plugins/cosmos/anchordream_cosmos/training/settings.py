"""What one training run is: the manifest's train section plus what it takes from generation."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..train_params import TrainParams


@dataclass
class TrainSettings:
    """The manifest's train section plus what it takes from the backbone's generation."""

    steps: int
    learning_rate: float
    batch_size: int
    lora_rank: int
    lora_alpha: float
    window: int
    condition_frames: int
    params: TrainParams

    def resumable_fields(self) -> dict:
        """Settings a resumed run must share with its checkpoint (steps may grow)."""
        out = dataclasses.asdict(self)
        out.pop("steps")
        out["params"] = self.params.model_dump()
        # how the losses are computed, not what they are: a resumed run may change these
        for key in ("checkpoint_every", "keep_checkpoints", "gradient_checkpointing", "latent_cache"):
            out["params"].pop(key)
        if not self.params.object_weight:   # off, the objective of checkpoints made before the option
            out["params"].pop("object_weight")
            out["params"].pop("object_threshold")
        if not self.params.first_window_share:   # likewise
            out["params"].pop("first_window_share")
        if self.params.mode == "full":   # no LoRA to shape
            del out["lora_rank"], out["lora_alpha"]
        return out
