"""Training the U-Net on labelled frames, resumable to the same weights.

The last ``holdout`` share of the episodes is held out: the IoU on them is measured at every
checkpoint. Each step draws its frames and their augmentation (a horizontal flip, a shift of
a few pixels, colour gains and offsets, blur, noise: what a generated frame does to a real
one) from (seed, step) alone, the learning rate is a function of the step, and a checkpoint
holds the weights, Adam's state and the log: a run resumed from its latest checkpoint ends
with the weights of one that never stopped.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from anchordream import atomic
from anchordream.errors import AnchorDreamError

from .network import forward, to_input

CHECKPOINTS = "checkpoints"
#: steps the learning rate takes to rise to its peak
WARMUP = 50
#: pixels a frame is shifted by at most
SHIFT = 3


def held_out(count: int, share: float) -> set[int]:
    """The episodes held out: the last ``share`` of ``count`` (at least one when any is asked
    for and two or more exist, never all)."""
    if share <= 0 or count < 2:
        return set()
    k = min(count - 1, max(1, round(count * share)))
    return set(range(count - k, count))


def batch(frames: np.ndarray, masks: np.ndarray, size: int, seed: int, step: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Step ``step``'s frames (N, 3, H, W) and masks (N, 1, H, W), float, augmented; drawn from (seed, step) alone."""
    rng = np.random.default_rng([seed, step])
    index = rng.integers(0, len(frames), size)
    frames, masks = frames[index].copy(), masks[index].copy()
    flip = rng.random(size) < 0.5
    shifts = rng.integers(-SHIFT, SHIFT + 1, (size, 2))
    gains = rng.uniform(0.75, 1.25, (size, 3, 1, 1)).astype(np.float32)
    offsets = rng.uniform(-0.12, 0.12, (size, 3, 1, 1)).astype(np.float32)
    blur = np.flatnonzero(rng.random(size) < 0.3)
    noise = rng.uniform(0, 0.05, (size, 1, 1, 1)).astype(np.float32)
    for i in range(size):
        if flip[i]:
            frames[i], masks[i] = frames[i, :, ::-1], masks[i, :, ::-1]
        frames[i], masks[i] = shifted(frames[i], *shifts[i]), shifted(masks[i], *shifts[i])
    x = to_input(frames) * torch.from_numpy(gains) + torch.from_numpy(offsets)
    if len(blur):
        chosen = torch.from_numpy(blur)
        x[chosen] = F.avg_pool2d(x[chosen], 3, stride=1, padding=1, count_include_pad=False)
    x = x + torch.from_numpy(rng.standard_normal(x.shape, dtype=np.float32) * noise)
    return x.clamp(0, 1), torch.from_numpy(masks[:, None].astype(np.float32))


def shifted(image: np.ndarray, dy: int, dx: int) -> np.ndarray:
    """``image`` moved by (dy, dx) pixels, its edge rows and columns repeated into the gap."""
    h, w = image.shape[:2]
    padded = np.pad(image, [(SHIFT, SHIFT), (SHIFT, SHIFT)] + [(0, 0)] * (image.ndim - 2), mode="edge")
    return padded[SHIFT - dy:SHIFT - dy + h, SHIFT - dx:SHIFT - dx + w]


def loss_of(weights: dict[str, torch.Tensor], frames: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy plus the soft Dice loss (the overlap the score measures, made smooth)."""
    logits = forward(weights, frames)
    probability = torch.sigmoid(logits)
    dice = 1 - (2 * (probability * masks).sum() + 1) / (probability.sum() + masks.sum() + 1)
    return F.binary_cross_entropy_with_logits(logits, masks) + dice


def learning_rate(step: int, steps: int, peak: float) -> float:
    """Linear warmup over the first steps, then cosine decay to 0 at ``steps``."""
    return peak * min(1.0, (step + 1) / WARMUP) * 0.5 * (1 + math.cos(math.pi * min(step, steps) / steps))


# -- checkpoints ---------------------------------------------------------------------------------
def save_checkpoint(folder: Path, step: int, weights: dict[str, torch.Tensor], optimizer, log: dict) -> Path:
    """``folder/checkpoints/step-N/``: weights, Adam's state (safetensors) and the log; older ones removed."""
    from safetensors.torch import save_file

    target = folder / CHECKPOINTS / f"step-{step}"
    state = optimizer.state_dict()["state"]
    moments = {f"{key}.{name}": torch.as_tensor(value).detach().clone()
               for i, name in enumerate(sorted(weights)) for key, value in state.get(i, {}).items()}
    with atomic.replacing_dir(target) as tmp:
        save_file({k: v.detach().cpu().contiguous() for k, v in weights.items()}, str(tmp / "weights.safetensors"))
        save_file({k: v.cpu().contiguous() for k, v in moments.items()}, str(tmp / "optimizer.safetensors"))
        atomic.write_json(tmp / "state.json", {"step": step, "log": log})
    for old in (folder / CHECKPOINTS).glob("step-*"):
        if old != target and old.name.removeprefix("step-").isdigit():
            shutil.rmtree(old, ignore_errors=True)
    return target


def latest_checkpoint(folder: Path) -> Path | None:
    found = [p for p in (folder / CHECKPOINTS).glob("step-*")
             if p.name.removeprefix("step-").isdigit() and (p / "state.json").is_file()]
    return max(found, key=lambda p: int(p.name.removeprefix("step-")), default=None)


def load_checkpoint(path: Path, weights: dict[str, torch.Tensor], optimizer) -> tuple[int, dict[str, Any]]:
    """Restore ``weights`` (in place) and ``optimizer``'s state from ``path``; its step and log."""
    from safetensors.torch import load_file

    saved = load_file(str(path / "weights.safetensors"))
    if set(saved) != set(weights) or any(saved[k].shape != weights[k].shape for k in weights):
        raise AnchorDreamError(f"the checkpoint {path} is of a segmenter of another width; start over with "
                               "`anchordream consistency train MANIFEST --restart`")
    with torch.no_grad():
        for name, value in saved.items():
            weights[name].copy_(value)
    moments = load_file(str(path / "optimizer.safetensors"))
    device = next(iter(weights.values())).device
    state = {}
    for i, name in enumerate(sorted(weights)):
        entry = {key: moments[f"{key}.{name}"].to(device if key != "step" else "cpu")
                 for key in ("step", "exp_avg", "exp_avg_sq") if f"{key}.{name}" in moments}
        if entry:
            state[i] = entry
    optimizer.load_state_dict({"state": state, "param_groups": optimizer.state_dict()["param_groups"]})
    info = json.loads((path / "state.json").read_text())
    return int(info["step"]), info["log"]
