"""The ``cosmos`` backbone: long, multi-view episodes through the anchored Video2World model.

The views are tiled into one frame, the episode is cut into windows of ``settings.window``
frames (the render padded with its last frame), each window after the first continues from
the last ``condition_frames`` frames already generated, the trajectory's in-window flag is
recomputed per window, and the output is cut back to the render's frame count and untiled
per camera. One seeded generator drives every window, so a seed gives one video. A tiled frame
whose sides the model cannot take (the paper's 180x320 views are no multiple of 16) is
generated at the nearest size it takes and resized back, so what comes out matches the render.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from anchordream.generation import (Backbone, GeneratedVideo, GenerationSettings, WindowRecord, as_views,
                                  in_window_flag, pad_frames, plan_windows, trajectory_features)
from anchordream.errors import AnchorDreamError
from anchordream.progress import progress_bar
from anchordream.tiling import TileLayout, tile, untile
from anchordream.trajectory import Trajectory

from .loading import load_pipeline, load_safety_checker
from .model_folder import ModelGeometry
from .lora import base_fingerprint, load_adapter, merge_adapters
from .params import CosmosParams
from .text_cache import TextEmbeddingCache
from .trajectory_embedder import fixed_length, set_embedder_mode

DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16, "float16": torch.float16}


class CosmosBackbone(Backbone):
    name = "cosmos"
    Params = CosmosParams

    def __init__(self, embodiment=None, *, model: str | Path, lora: Sequence[str | Path] = (),
                 lora_weights: Sequence[float] | None = None, merge_lora: bool = False, device: str = "auto",
                 dtype: str = "auto", cpu_offload: bool = False, vae_tiling: bool = False,
                 anchor_init: str = "copy", trajectory_length: int = 512, use_trajectory: bool = True,
                 trajectory_features: str = "auto", trajectory_padding: str = "auto",
                 text_cache: str | Path | None = None, max_sequence_length: int = 512,
                 rope_fps_modulation: bool = False, safety_checker: str = "guardrail"):
        self.device = torch.device("cuda" if device == "auto" and torch.cuda.is_available() else
                                   "cpu" if device == "auto" else device)
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise AnchorDreamError(f"device {device!r} asked for but no GPU is visible; use device=cpu")
        if dtype == "auto":
            dtype = "bfloat16" if self.device.type == "cuda" else "float32"
        if self.device.type == "cpu" and dtype != "float32":
            raise AnchorDreamError(f"dtype {dtype} is for GPUs; on the CPU use float32")
        if cpu_offload and self.device.type != "cuda":
            raise AnchorDreamError("cpu_offload moves models to a GPU as they are used; it needs device cuda")
        if safety_checker not in ("guardrail", "none"):
            raise AnchorDreamError(f"safety_checker must be guardrail or none, got {safety_checker!r}")
        self.safety_checker = safety_checker
        self.dtype = DTYPES[dtype]
        self.model_folder = Path(model)   # what a full training run copies the other components from
        self.pipe = load_pipeline(model, dtype=self.dtype, anchor_init=anchor_init,
                                  trajectory_length=trajectory_length)
        self.pipe.set_progress_bar_config(disable=True)
        self.transformer = self.pipe.transformer
        # a setting of this run, not of the weights: whatever the folder's config says
        self.transformer.register_to_config(rope_fps_modulation=rope_fps_modulation)
        self.fingerprint = base_fingerprint(self.transformer)
        self.adapters = self._load_adapters([Path(p) for p in lora], lora_weights)
        self._settle_trajectory_modes(trajectory_features, trajectory_padding, lora)
        if merge_lora and self.adapters:
            merge_adapters(self.transformer)
        if cpu_offload:
            self.pipe.enable_model_cpu_offload(device=self.device)
        else:
            self.pipe.to(self.device)
        if vae_tiling:
            if not hasattr(self.pipe.vae, "enable_tiling"):
                raise AnchorDreamError("backbone.params.vae_tiling is for the Wan VAE; this model's patch "
                                       "autoencoder encodes each patch alone and needs no tiling: set it false")
            self.pipe.vae.enable_tiling()
        self.use_trajectory = use_trajectory
        self.max_sequence_length = max_sequence_length
        self.embodiment = embodiment
        self.text_cache = TextEmbeddingCache(text_cache, self._encoder_fingerprint()) if text_cache else None

    # -- loading -----------------------------------------------------------------------
    def _load_adapters(self, folders: list[Path], weights: Sequence[float] | None) -> list[str]:
        if weights is not None and len(weights) != len(folders):
            raise AnchorDreamError(f"{len(weights)} lora_weights for {len(folders)} adapters; give one each")
        names = [f"adapter{i}" for i in range(len(folders))]
        for i, (name, folder) in enumerate(zip(names, folders)):
            load_adapter(self.transformer, folder, name=name, fingerprint=self.fingerprint, load_modules=i == 0)
        if names:
            self.transformer.set_adapters(names, list(weights) if weights is not None else None)
        return names

    def _ready_safety_checker(self) -> None:
        """The guardrail is loaded at the first generation, not with the model: it brings models
        of its own, which a backbone built for training never runs."""
        if self.safety_checker == "guardrail" and self.pipe.safety_checker is None:
            self.pipe.safety_checker = load_safety_checker(self.safety_checker)

    def _encoder_fingerprint(self) -> str:
        encoder = self.pipe.text_encoder
        digest = hashlib.sha256(json.dumps(encoder.config.to_dict(), sort_keys=True, default=str).encode())
        digest.update(encoder.get_input_embeddings().weight.detach().flatten()[:1 << 20].float().cpu().numpy().tobytes())
        digest.update(str(len(self.pipe.tokenizer)).encode())
        return digest.hexdigest()

    # -- text --------------------------------------------------------------------------
    def encode_text(self, prompt: str) -> torch.Tensor:
        """(1, max_sequence_length, width) T5 embeddings, from the cache when present."""
        if self.text_cache is not None:
            cached = self.text_cache.get(prompt, self.max_sequence_length)
            if cached is not None:
                return cached.to(self.pipe._execution_device, self.transformer.dtype)
        embeds = self.pipe._get_t5_prompt_embeds(prompt, max_sequence_length=self.max_sequence_length,
                                                 device=self.pipe._execution_device)
        if self.text_cache is not None:
            self.text_cache.put(prompt, self.max_sequence_length, embeds)
        return embeds.to(self.transformer.dtype)

    # -- generation --------------------------------------------------------------------
    def generate(self, render, prompt: str, trajectory: Trajectory | None = None,
                 settings: GenerationSettings | None = None, *, context: np.ndarray | None = None,
                 ) -> GeneratedVideo:
        from diffusers.pipelines.cosmos.pipeline_cosmos2_video2world import DEFAULT_NEGATIVE_PROMPT

        settings = settings or GenerationSettings()
        views = as_views(render)
        total, height, width = views[0].shape[:3]
        layout = TileLayout.for_views(len(views), height, width, settings.tile_mode)
        tiled = tile(views, layout) if len(views) > 1 else views[0]
        frame_shape = tiled.shape[1:3]
        model_shape = self._check_size(frame_shape, settings.window, resize=True)
        if not prompt or not prompt.strip():
            raise AnchorDreamError("the prompt is empty; describe the task (e.g. 'pick up the red cube')")
        if trajectory is not None and len(trajectory) != total:
            raise AnchorDreamError(
                f"render has {total} frames but trajectory {trajectory.id!r} has {len(trajectory)} steps; "
                "render the same trajectory you pass")
        if context is not None:
            context = self._check_context(context, frame_shape)
        model_render = _resized(tiled, model_shape)
        model_context = None if context is None else _resized(context, model_shape)
        features = self._features(trajectory)
        fps = settings.fps or (trajectory.fps if trajectory is not None else 16)

        self._ready_safety_checker()
        self.pipe.check_prompt(prompt)
        prompt_embeds = self.encode_text(prompt)
        negative = (self.encode_text(settings.negative_prompt or DEFAULT_NEGATIVE_PROMPT)
                    if settings.guidance > 1 else None)
        generator = torch.Generator("cpu").manual_seed(settings.seed)
        windows = plan_windows(total, settings.window, settings.condition_frames)
        out = np.zeros_like(model_render)
        records = []
        for w in windows:
            condition = model_context if w.index == 0 else out[w.start:w.start + w.condition]
            traj = mask = None
            if features is not None:
                flagged = np.concatenate([features, in_window_flag(total, w)[:, None]], axis=1)
                traj, mask = fixed_length(flagged, self.transformer.config.trajectory_length)
                traj, mask = torch.from_numpy(traj)[None], torch.from_numpy(mask)[None]
            with progress_bar(f"window {w.index + 1}/{len(windows)}: denoising", settings.steps) as advance:
                _, frames = self.pipe.denoise_window(
                    self._to_video(pad_frames(model_render[w.start:], settings.window)), prompt_embeds, negative,
                    condition=None if condition is None else self._to_video(condition),
                    trajectory=traj, trajectory_mask=mask, num_inference_steps=settings.steps,
                    guidance_scale=settings.guidance, fps=int(round(fps)), generator=generator,
                    on_step=advance)
            keep = frames[w.condition:min(w.stop, total) - w.start]
            out[w.start + w.condition:w.start + w.condition + len(keep)] = keep
            given = context if w.index == 0 else _resized(condition, frame_shape)
            records.append(WindowRecord(w, None if given is None else given.copy(), _resized(frames, frame_shape)))
        out = _resized(out, frame_shape)
        return GeneratedVideo(views=untile(out, layout) if len(views) > 1 else [out], fps=fps,
                              tiled=out, windows=records)

    @property
    def uses_trajectory(self) -> bool:
        """Whether generation is conditioned on trajectory features (the model has an embedder)."""
        return self.use_trajectory and self.transformer.trajectory_embedder is not None

    def _features(self, trajectory: Trajectory | None) -> np.ndarray | None:
        if trajectory is None or not self.uses_trajectory:
            return None
        if self.embodiment is None:
            raise AnchorDreamError(
                f"trajectory {trajectory.id!r} given but this backbone was built without an embodiment, whose "
                "FK gives the trajectory features: anchordream.backbone('cosmos', anchordream.embodiment(name), ...)")
        return trajectory_features(trajectory, self.embodiment, mode=self.transformer.trajectory_embedder.mode)

    def _settle_trajectory_modes(self, features: str, padding: str, adapters: Sequence[str | Path]) -> None:
        """The manifest's trajectory modes given to the embedder; with an adapter, which set its
        embedder's modes when loaded, they must be its (or auto)."""
        embedder = self.transformer.trajectory_embedder
        if embedder is None:
            return
        have = {"trajectory_features": embedder.mode, "trajectory_padding": embedder.config.padding}
        asked = {k: v for k, v in (("trajectory_features", features), ("trajectory_padding", padding)) if v != "auto"}
        for key, value in asked.items():
            if adapters and value != have[key]:
                raise AnchorDreamError(
                    f"backbone.params.{key} is {value!r} but adapter {adapters[0]} was trained with "
                    f"{have[key]!r}; set it to {have[key]!r} or auto")
        want = {**have, **asked}
        if want["trajectory_features"] != have["trajectory_features"] and embedder.proj.weight.any():
            raise AnchorDreamError(
                f"backbone.params.trajectory_features is {features!r} but the model's trained trajectory embedder "
                f"takes {have['trajectory_features']!r} features; set it to {have['trajectory_features']!r} or auto")
        set_embedder_mode(self.transformer, want["trajectory_features"], want["trajectory_padding"])

    @classmethod
    def convert_checkpoint(cls, src: str | Path, out: str | Path, *, base: str | Path | None = None,
                           lora_alpha: float | None = None) -> dict:
        """An imaginaire-layout checkpoint (the authors' released model) as an adapter folder."""
        from .convert import convert_checkpoint

        return convert_checkpoint(src, out, base=base, lora_alpha=lora_alpha)

    @classmethod
    def build_example(cls, folder: Path, seed: int = 0) -> Path:
        from .tiny import build_tiny_model

        return build_tiny_model(folder, seed=seed)

    def _check_size(self, frame_shape: tuple[int, int], window: int, *, resize: bool = False) -> tuple[int, int]:
        """Refuse what the model cannot take; return the size it takes frames of ``frame_shape`` at.
        Without ``resize`` that must be their own size (generation and the trainer both resize)."""
        # the same arithmetic `anchordream validate` applies to the folder's configs (model_folder)
        geometry = ModelGeometry.from_configs(self.transformer.config, self.pipe.vae.config)
        problems = geometry.problems(frame_shape, window)
        if problems:
            raise AnchorDreamError(problems[0])
        model_shape = geometry.model_shape(frame_shape)
        if not resize and model_shape != tuple(frame_shape):
            raise AnchorDreamError(
                f"the frames are {frame_shape[0]}x{frame_shape[1]}; this model needs both sides divisible by "
                f"{geometry.divisor}: record and render at such a size (e.g. {model_shape[0]}x{model_shape[1]})")
        return model_shape

    @staticmethod
    def _check_context(context: np.ndarray, frame_shape: tuple[int, int]) -> np.ndarray:
        context = np.asarray(context)
        if context.ndim == 3:
            context = context[None]
        if context.ndim != 4 or context.shape[1:] != (*frame_shape, 3) or context.dtype != np.uint8:
            raise AnchorDreamError(
                f"context frames must be (c, {frame_shape[0]}, {frame_shape[1]}, 3) uint8 like the (tiled) "
                f"render, got {context.shape} {context.dtype}")
        return context

    def _to_video(self, frames: np.ndarray) -> torch.Tensor:
        """uint8 (F, H, W, 3) -> (1, 3, F, H, W) in [-1, 1], by the stock video processor."""
        video = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2)[None].float() / 255
        return self.pipe.video_processor.preprocess_video(video, *frames.shape[1:3])


def _resized(frames: np.ndarray, shape: tuple[int, int], chunk: int = 16) -> np.ndarray:
    """uint8 (F, H, W, 3) frames at ``shape`` (the same array if already so): bilinear,
    antialiased when shrinking; a few frames at a time, since an episode's frames as float
    would take gigabytes."""
    if frames.shape[1:3] == tuple(shape):
        return frames
    out = np.empty((len(frames), *shape, 3), dtype=np.uint8)
    for start in range(0, len(frames), chunk):
        video = torch.from_numpy(np.ascontiguousarray(frames[start:start + chunk])).permute(0, 3, 1, 2).float()
        video = torch.nn.functional.interpolate(video, size=shape, mode="bilinear", antialias=True,
                                                align_corners=False)
        out[start:start + chunk] = video.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1).numpy()
    return out
