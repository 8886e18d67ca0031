"""The network: a small fully convolutional U-Net from an RGB frame to robot logits.

Four levels (1/2, 1/4 and 1/8 of the frame; ``width``, 2x and 4x channels; two 3x3
convolutions a level, group norm and ReLU) and a decoder that ends at full resolution on the
input frame itself, so that thin parts (fingers a pixel or two wide at 96x96) keep their
edges: about 68,000 parameters at width 12. Plain functions of a dict of tensors, so the
weights are a flat safetensors file by name.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def layers(width: int) -> dict[str, tuple[int, int, int]]:
    """Every convolution: name -> (input channels, output channels, kernel size), in order."""
    w = width
    return {
        "stem.0": (3, w, 3), "stem.1": (w, w, 3),
        "down1.0": (w, 2 * w, 3), "down1.1": (2 * w, 2 * w, 3),
        "down2.0": (2 * w, 4 * w, 3), "down2.1": (4 * w, 4 * w, 3),
        "up1.0": (6 * w, 2 * w, 3), "up1.1": (2 * w, 2 * w, 3),
        "up0.0": (3 * w, w, 3), "up0.1": (w, w, 3),
        "refine": (w + 3, w, 3), "head": (w, 1, 1),
    }


#: the convolutions that halve the resolution
STRIDED = {"stem.0", "down1.0", "down2.0"}


def parameter_count(width: int) -> int:
    """How many numbers a network of ``width`` learns."""
    return sum(cout * cin * k * k + cout * (1 if name == "head" else 3) for name, (cin, cout, k) in layers(width).items())


def init_weights(width: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """Fresh weights (He-normal convolutions, zero biases, unit norms), the same for the same seed."""
    generator = torch.Generator().manual_seed(seed)
    weights = {}
    for name, (cin, cout, k) in layers(width).items():
        weights[f"{name}.weight"] = torch.randn((cout, cin, k, k), generator=generator) * (2.0 / (cin * k * k)) ** 0.5
        weights[f"{name}.bias"] = torch.zeros(cout)
        if name != "head":
            weights[f"{name}.norm.weight"] = torch.ones(cout)
            weights[f"{name}.norm.bias"] = torch.zeros(cout)
    return weights


def forward(weights: dict[str, torch.Tensor], frames: torch.Tensor) -> torch.Tensor:
    """Robot logits (N, 1, H, W) of ``frames`` (N, 3, H, W) float in [0, 1]; any H and W
    (padded inside to a multiple of 8)."""
    def conv(name, x):
        kernel = weights[f"{name}.weight"]
        x = F.conv2d(x, kernel, weights[f"{name}.bias"], stride=2 if name in STRIDED else 1,
                     padding=kernel.shape[-1] // 2)
        if name == "head":
            return x
        groups = 4 if x.shape[1] % 4 == 0 else 1
        return F.relu(F.group_norm(x, groups, weights[f"{name}.norm.weight"], weights[f"{name}.norm.bias"]))

    def up(x, like):
        return F.interpolate(x, size=like.shape[-2:], mode="bilinear", align_corners=False)

    height, width = frames.shape[-2:]
    x = F.pad(frames - 0.5, (0, -width % 8, 0, -height % 8), mode="replicate")
    s1 = conv("stem.1", conv("stem.0", x))
    s2 = conv("down1.1", conv("down1.0", s1))
    s3 = conv("down2.1", conv("down2.0", s2))
    u2 = conv("up1.1", conv("up1.0", torch.cat([up(s3, s2), s2], 1)))
    u1 = conv("up0.1", conv("up0.0", torch.cat([up(u2, s1), s1], 1)))
    return conv("head", conv("refine", torch.cat([up(u1, x), x], 1)))[..., :height, :width]


def to_input(frames: np.ndarray, device: str = "cpu") -> torch.Tensor:
    """(N, H, W, 3) uint8 frames as the network's (N, 3, H, W) float input."""
    return torch.from_numpy(np.ascontiguousarray(frames)).to(device).permute(0, 3, 1, 2).float() / 255
