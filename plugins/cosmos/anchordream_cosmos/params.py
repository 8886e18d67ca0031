"""The cosmos backbone's parameters (the manifest's ``backbone.params``); light, no torch."""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from .model_folder import render_problems, run_problems

GUARDRAIL_MISSING = (
    "backbone.params.safety_checker is guardrail (the default) but cosmos_guardrail is not installed: "
    "pip install cosmos_guardrail, or set backbone.params.safety_checker: none (the NVIDIA Open Model License "
    "ends your rights to the weights if you disable their guardrail without a substantially similar one of "
    "your own: README, real Cosmos weights)")


def guardrail_missing(safety_checker: str) -> bool:
    """Whether ``safety_checker`` asks for the Cosmos guardrail and its package is not installed."""
    return safety_checker == "guardrail" and importlib.util.find_spec("cosmos_guardrail") is None


class CosmosParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    model: Path = Field(description="local diffusers-format Cosmos-Predict2 Video2World folder")
    lora: list[Path] = Field(default_factory=list, description="adapter folders, applied together")
    lora_weights: list[float] | None = Field(None, description="one weight per adapter (default 1)")
    merge_lora: bool = Field(False, description="fold the adapters into the weights (faster)")
    device: str = Field("auto", description="auto (cuda if available), cpu, cuda, cuda:N")
    dtype: Literal["auto", "float32", "bfloat16", "float16"] = Field(
        "auto", description="auto: bfloat16 on a GPU, float32 on a CPU")
    cpu_offload: bool = Field(False, description="keep models on the CPU until used (GPU only)")
    vae_tiling: bool = Field(False, description="decode the VAE in tiles (less memory)")
    anchor_init: Literal["copy", "zero"] = Field(
        "copy", description="new render-channel weights when the folder holds a stock transformer")
    trajectory_length: int = Field(512, ge=0, description="trajectory tokens when expanding a stock model")
    use_trajectory: bool = Field(True, description="append trajectory tokens to the text tokens")
    trajectory_features: Literal["auto", "opening", "finger_joints", "rotation_6d"] = Field(
        "auto", description="per-step trajectory features: opening (pose + gripper opening 0..1), "
        "finger_joints (pose + the two finger joint positions: the released AnchorDream RoboCasa model's), "
        "rotation_6d (position, the rotation's first two columns, opening: what anchordream-cosmos-init builds); "
        "auto: the adapter's, else the model's")
    trajectory_padding: Literal["auto", "zero", "bias"] = Field(
        "auto", description="padded trajectory tokens: zero, or bias (padded rows through the linear layer, "
        "as the released model was trained); auto: the adapter's, else zero")
    text_cache: Path | None = Field(None, description="folder caching T5 embeddings as safetensors")
    max_sequence_length: int = Field(512, ge=1, description="T5 tokens per prompt")
    rope_fps_modulation: bool = Field(
        False, description="stretch temporal positions by 24/fps as stock diffusers does (the released "
                           "checkpoints were trained without)")

    safety_checker: Literal["guardrail", "none"] = Field(
        "guardrail", description="guardrail: NVIDIA's Cosmos guardrail (package cosmos_guardrail) checks each "
        "prompt and generated video, as the stock Cosmos pipeline does; none: no check (read the README first)")

    def check_run(self, frame_shape: tuple[int, int], window: int,
                  render: Mapping[str, Any] | None = None) -> list[str]:
        """The safety checker's package, the model folder's shape, then the frame size and window
        against its configs, and the manifest's renderer parameters ``render`` against the renders
        the model was trained on (JSON only; the run-check contract of ``anchordream.config.run_checks``)."""
        problems = [GUARDRAIL_MISSING] if guardrail_missing(self.safety_checker) else []
        problems += run_problems(self.model, frame_shape, window)
        return problems + (render_problems(self.model, render, self.lora) if render is not None else [])
