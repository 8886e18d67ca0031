"""The ``unet`` segmenter component: trains the network into a folder and loads it back.

A trained segmenter is a folder: ``model.safetensors`` (the weights by name) and
``segmenter.json`` (written last: the format, the width, the view size it was trained at, the
weights' SHA-256, how it was trained and its IoU on the held-out seed frames), beside
``log.json`` (loss per step, held-out IoU per checkpoint) and ``checkpoints/step-N/``.
Frames of another size than the training views are resized to it and the masks back.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from anchordream import atomic
from anchordream.consistency.score import iou
from anchordream.consistency.segmenters import MARKER
from anchordream.errors import AnchorDreamError

from .params import UNetParams

FORMAT = "anchordream-unet-segmenter"
WEIGHTS = "model.safetensors"
LOG = "log.json"
#: frames a forward pass takes at a time (memory stays small at any episode length)
BATCH = 64


class TrainedUNet:
    """A trained U-Net: :meth:`masks` of frames."""

    def __init__(self, weights: dict, config: dict[str, Any], device: str = "cpu"):
        self.weights = {k: v.to(device) for k, v in weights.items()}
        self.config = config
        self.device = device

    def probabilities(self, frames: np.ndarray) -> np.ndarray:
        """(N, H, W) float32 robot probabilities of (N, H, W, 3) uint8 frames."""
        import torch
        import torch.nn.functional as F

        from .network import forward, to_input

        frames = np.asarray(frames)
        if frames.ndim != 4 or frames.shape[-1] != 3:
            raise AnchorDreamError(f"the segmenter takes (N, H, W, 3) RGB frames, got shape {frames.shape}")
        size = tuple(frames.shape[1:3])
        trained = tuple(self.config.get("view_size") or size)
        out = []
        with torch.inference_mode():
            for start in range(0, len(frames), BATCH):
                x = to_input(frames[start:start + BATCH], self.device)
                if size != trained:
                    x = F.interpolate(x, size=trained, mode="bilinear", align_corners=False, antialias=True)
                logits = forward(self.weights, x)
                if size != trained:
                    logits = F.interpolate(logits, size=size, mode="bilinear", align_corners=False)
                out.append(torch.sigmoid(logits)[:, 0].float().cpu().numpy())
        return np.concatenate(out) if out else np.zeros((0, *size), np.float32)

    def masks(self, frames: np.ndarray) -> np.ndarray:
        """(N, H, W) bool: where the robot is (probability above one half)."""
        return self.probabilities(frames) > 0.5


class UNetSegmenter:
    """Trains (:meth:`train`) and loads (:meth:`load`) the U-Net with its parameters."""

    Params = UNetParams

    def __init__(self, **params):
        self.params = UNetParams.model_construct(**{**UNetParams().model_dump(), **params})

    def load(self, folder: str | Path) -> TrainedUNet:
        from safetensors.torch import load_file

        from .network import init_weights

        folder = Path(folder)
        if not (folder / MARKER).is_file() or not (folder / WEIGHTS).is_file():
            raise AnchorDreamError(f"{folder} holds no trained robot segmenter ({MARKER}, {WEIGHTS}); train one "
                                   "with `anchordream consistency train MANIFEST`")
        config = json.loads((folder / MARKER).read_text())
        if config.get("format") != FORMAT:
            raise AnchorDreamError(f"{folder / MARKER} is not a unet segmenter's (format {config.get('format')!r}); "
                                   "set consistency.name to the segmenter that wrote it, or train again with --restart")
        weights = load_file(str(folder / WEIGHTS))
        if set(weights) != set(init_weights(int(config["width"]))):
            raise AnchorDreamError(f"{folder / WEIGHTS} does not hold a width-{config['width']} segmenter's weights; "
                                   "train it again with `anchordream consistency train MANIFEST --restart`")
        return TrainedUNet(weights, config, self.params.device)

    def train(self, frames: Callable[[], Any], folder: str | Path, restart: bool = False,
              progress: Callable[[int, float], None] | None = None) -> dict[str, Any]:
        import torch

        from .network import init_weights
        from .training import (CHECKPOINTS, batch, held_out, latest_checkpoint, learning_rate, load_checkpoint,
                               loss_of, save_checkpoint)

        p, folder = self.params, Path(folder)
        if restart:
            for name in (CHECKPOINTS, LOG, WEIGHTS, MARKER):
                target = folder / name
                shutil.rmtree(target) if target.is_dir() else target.unlink(missing_ok=True)
        weights = {k: v.to(p.device).requires_grad_(True) for k, v in init_weights(p.width, p.seed).items()}
        optimizer = torch.optim.Adam([weights[k] for k in sorted(weights)], lr=p.learning_rate)
        log: dict[str, Any] = {"loss": [], "holdout_iou": {}}
        step = 0
        checkpoint = latest_checkpoint(folder)
        if checkpoint is not None:
            step, log = load_checkpoint(checkpoint, weights, optimizer)
        if step >= p.steps and (folder / MARKER).is_file():
            done = json.loads((folder / MARKER).read_text())
            return {**log, "started_at": step, "step": step, "holdout_iou": done.get("holdout_iou")}
        data = frames()
        test = held_out(len(data.ids), p.holdout)
        train, held = data.subset(set(range(len(data.ids))) - test), data.subset(test)
        started_at, started = step, time.perf_counter()
        while step < p.steps:
            for group in optimizer.param_groups:
                group["lr"] = learning_rate(step, p.steps, p.learning_rate)
            x, y = batch(train.frames, train.masks, p.batch_size, p.seed, step)
            loss = loss_of(weights, x.to(p.device), y.to(p.device))
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            step += 1
            value = loss.item()
            log["loss"].append(round(value, 5))
            if progress is not None:
                progress(step, value)
            if step % p.checkpoint_every == 0 or step == p.steps:
                if len(held):
                    model = TrainedUNet({k: v.detach() for k, v in weights.items()}, {}, p.device)
                    log["holdout_iou"][str(step)] = round(iou(model.masks(held.frames), held.masks), 4)
                save_checkpoint(folder, step, weights, optimizer, log)
        log["seconds_per_step"] = round((time.perf_counter() - started) / max(1, step - started_at), 4)
        measured = log["holdout_iou"].get(str(step))
        self._save(folder, weights, {
            "steps": step, "holdout_iou": measured, "view_size": list(data.frames.shape[1:3]),
            "trained_on": {"episodes": len(data.ids), "frames": len(data),
                           "held_out": [data.ids[i] for i in sorted(test)]},
            "params": p.model_dump()})
        atomic.write_json(folder / LOG, log)
        return {**log, "started_at": started_at, "step": step, "holdout_iou": measured}

    def _save(self, folder: Path, weights: dict, record: dict[str, Any]) -> None:
        """The weights, then ``segmenter.json`` (last: the folder is a trained segmenter once it is there)."""
        from safetensors.torch import save_file

        with atomic.replacing(folder / WEIGHTS) as tmp:
            save_file({k: v.detach().cpu().contiguous() for k, v in weights.items()}, str(tmp))
        digest = hashlib.sha256((folder / WEIGHTS).read_bytes()).hexdigest()
        atomic.write_json(folder / MARKER, {"format": FORMAT, "width": self.params.width, **record,
                                            "weights_sha256": digest})
