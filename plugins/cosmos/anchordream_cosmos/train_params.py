"""The cosmos trainer's parameters (the manifest's ``train.params``); light, no torch.

The objective's defaults are the published training configs of the model this toolkit
fine-tunes: Jay-Ye/AnchorDream (the paper's code, a fork of Cosmos-Predict2:
``cosmos_predict2/configs/traj_conditioned/config_traj_conditioned.py``,
``cosmos_predict2/models/video2world_model.py``) and nvidia-cosmos/cosmos-predict2
(``cosmos_predict2/configs/base/config_video2world.py``, ``models/video2world_model.py``).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class TrainParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mode: Literal["lora", "full"] = Field(
        "lora", description="lora: LoRA on the blocks + the patch and trajectory embedders, all else frozen, "
                            "written as train.output/adapter/; full: every transformer weight trained (a model "
                            "built from scratch, anchordream-cosmos-init), written as the model folder "
                            "train.output/model/ that backbone.model can point at")
    seed: int = Field(0, description="random seed: LoRA init, windows, noise; the same seed gives the same adapter")
    warmup_steps: int = Field(0, ge=0, description="steps over which the learning rate rises linearly to "
                                                   "train.learning_rate (0: none)")
    checkpoint_every: int = Field(100, ge=1, description="steps between checkpoints (one is always written at the end)")
    keep_checkpoints: int = Field(2, ge=1, description="most recent checkpoints kept on disk")
    max_grad_norm: float = Field(1.0, gt=0, description="gradient clipping (global L2 norm)")
    weight_decay: float = Field(0.01, ge=0, description="AdamW weight decay")
    mixed_precision: Literal["no", "bf16"] = Field(
        "no", description="bf16: autocast the transformer (weights and optimiser stay float32); on a GPU, or on a CPU "
                          "with bf16 instructions (AVX512-BF16, AMX), where it is faster: benchmarks/precision.py")
    log_sigma_mean: float = Field(
        0.0, description="mean of log(sigma) before the video adjustment: Cosmos-Predict2 Video2World's EDMSDE "
                         "p_mean=0.0 (config_video2world.py at its first release; its scheduler's sample_sigma "
                         "draws the same N(0, 1) since)")
    log_sigma_std: float = Field(1.0, gt=0, description="spread of log(sigma): Cosmos-Predict2's EDMSDE p_std=1.0")
    adjust_video_noise: bool = Field(
        True, description="multiply sigma by sqrt(latent frames of the window), as Cosmos-Predict2 Video2World "
                          "(adjust_video_noise=True, sqrt(state_t); AnchorDream's state_t=48: x6.93)")
    high_sigma_ratio: float = Field(
        0.0, ge=0, le=1, description="share of samples whose sigma is drawn log-uniform in [200, 100000] instead "
                                     "(Cosmos-Predict2's high-sigma strategy): 0 in AnchorDream's config, 0.05 in "
                                     "cosmos-predict2's default 2B Video2World training config")
    loss_weighting: Literal["edm", "uniform"] = Field(
        "edm", description="per-sigma weight of the x0 error: 'edm' (sigma^2 + sigma_data^2) / (sigma sigma_data)^2, "
                           "AnchorDream's and Cosmos-Predict2's first release; 'uniform' (1 + sigma)^2 / sigma^2, "
                           "cosmos-predict2 since August 2025 (a uniform weight on the velocity error)")
    loss_scale: float = Field(10.0, gt=0, description="the loss's factor: Cosmos-Predict2 Video2World loss_scale=10")
    text_dropout: float = Field(
        0.2, ge=0, le=1, description="share of samples trained without their prompt, which classifier-free "
                                     "guidance relies on: TextAttr dropout_rate=0.2 in AnchorDream's and "
                                     "Cosmos-Predict2's Video2World configs")
    text_dropout_to: Literal["empty", "zeros"] = Field(
        "empty", description="what a dropped prompt becomes: the empty prompt's T5 embedding, or zeros (what "
                             "Cosmos-Predict2's TextAttr dropout does to the embedding)")
    trajectory_dropout: float = Field(
        0.0, ge=0, le=1, description="share of samples whose trajectory tokens are all masked (AnchorDream: 0)")
    min_condition_latent_frames: int = Field(
        0, ge=0, description="fewest clean conditioning latent frames (AnchorDream: min_num_conditional_frames=0); "
                             "the count is uniform from min to max, as Cosmos-Predict2's randint")
    max_condition_latent_frames: int = Field(
        2, ge=0, description="most clean conditioning latent frames (AnchorDream and Cosmos-Predict2: "
                             "max_num_conditional_frames=2, the 5 frames a later window continues from)")
    first_window_share: float = Field(
        0.0, ge=0, le=1, description="share of samples drawn as the generation's first window: start 0 and no "
                                     "conditioning frame, the case where nothing but the render's future and the "
                                     "trajectory tokens can place the scene (with uniform starts and counts it is "
                                     "1 sample in starts x (max - min + 1), about 1 in 56 for 27-frame seeds in "
                                     "9-frame windows); 0: Cosmos' uniform draw")

    object_weight: float = Field(
        0.0, ge=0, description="extra loss weight on the latent positions that show the scene's objects: 1 + this "
                               "there, 1 elsewhere (training.object_weights: pixels off the seeds' median frame by "
                               "more than object_threshold, outside the render's robot mask); 0: Cosmos' objective. "
                               "For a model trained from scratch whose objects are a few pixels of the frame")
    object_threshold: float = Field(
        24.0, gt=0, description="grey levels (RMS over the colour channels) a pixel must differ from the seeds' "
                                "median frame by to count as an object's, with object_weight")

    gradient_checkpointing: bool | None = Field(
        None, description="recompute each transformer block's activations in the backward pass instead of "
                          "keeping them (about a third more compute for a fraction of the activation memory, "
                          "which the 2B at 189 frames needs); null: on on a GPU, off on the CPU")
    latent_cache: bool = Field(
        True, description="encode every window a step may draw through the VAE once, before training, into "
                          "train.output/latents/ (safetensors), and stream each step's latents from there; "
                          "false: encode each step's windows anew (same losses, slower)")
    window_stride: int = Field(
        1, ge=1, description="window starts are drawn from the multiples of this; the latent cache holds one "
                             "latent per start, so a stride of n divides its size by n (raise it for long "
                             "windows: 189 frames overlap so much that a stride of 8 loses little)")

    @model_validator(mode="after")
    def _condition_range(self) -> TrainParams:
        if self.min_condition_latent_frames > self.max_condition_latent_frames:
            raise ValueError(f"min_condition_latent_frames {self.min_condition_latent_frames} is above "
                             f"max_condition_latent_frames {self.max_condition_latent_frames}; lower it")
        return self
