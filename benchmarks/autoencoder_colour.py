"""Can a model's autoencoder show the cube at all? The truth frames through each model's VAE.

A generated video is decoded through the model's autoencoder, so what that autoencoder loses no
model on its latents can paint. For a replay folder (``anchordream-robosuite-replay``'s output,
or ``benchmarks/validity.py``'s ``truth/``) and one or more model folders, every truth frame is
encoded and decoded (each frame alone, so any diffusers-style VAE takes it) and compared with
the truth:

- PSNR over the whole frame and inside the cube's segmentation;
- the cube's redness, R - (G + B) / 2 averaged over its segmentation, in the truth and after the
  round trip (the colour the validity benchmark's detector looks for);
- how often ``validity.py``'s colour detector finds the cube in the round-tripped frames where
  the truth shows it, against how often it finds it in the truth itself.

    .venv/bin/python benchmarks/autoencoder_colour.py validity-run/truth \\
        plugins/robosuite/anchordream_robosuite/models/lift validity-run/models/full/init

The figures bound the benchmark's: a perfect transformer on those latents draws the round trip.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch


def redness(frames: np.ndarray) -> np.ndarray:
    frames = frames.astype(np.float64)
    return frames[..., 0] - 0.5 * (frames[..., 1] + frames[..., 2])


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    err = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float("inf") if err == 0 else 10 * np.log10(255 ** 2 / err)


def round_trip(vae, frames: np.ndarray, chunk: int = 64) -> np.ndarray:
    """(N, H, W, 3) uint8 frames encoded and decoded one frame a video, as uint8."""
    out = []
    with torch.no_grad():
        for start in range(0, len(frames), chunk):
            x = torch.from_numpy(frames[start:start + chunk]).float().div(127.5).sub(1)
            x = x.permute(0, 3, 1, 2)[:, :, None].to(vae.dtype)            # (B, 3, 1, H, W)
            y = vae.decode(vae.encode(x).latent_dist.mode(), return_dict=False)[0]
            y = y[:, :, 0].permute(0, 2, 3, 1).float().add(1).mul(127.5).round().clamp(0, 255)
            out.append(y.numpy().astype(np.uint8))
    return np.concatenate(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("truth", type=Path, help="a replay folder (index.json, lerobot/, truth/)")
    parser.add_argument("models", type=Path, nargs="+", help="model folders (model_index.json, vae/)")
    parser.add_argument("--episodes", type=int, default=50, help="truth episodes read (the first ones)")
    args = parser.parse_args(argv)
    from anchordream.errors import AnchorDreamError
    from anchordream_cosmos.loading import load_vae
    from anchordream_robosuite.fidelity import ColourDetector
    from anchordream_robosuite.replay import read_truth

    try:
        episodes = read_truth(args.truth)[:args.episodes]
        vaes = {}
        for model in args.models:
            vaes[model] = load_vae(model)   # a missing or damaged folder: AnchorDreamError, one line
    except AnchorDreamError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    frames = np.concatenate([e["frames"] for e in episodes])
    cube = np.concatenate([e["labels"] == e["cube_label"] for e in episodes])
    shown = cube.reshape(len(cube), -1).sum(1) >= 3           # frames whose truth shows the cube
    detector = ColourDetector()

    def found(images: np.ndarray) -> float:
        return float(np.mean([detector.blob(f).any() for f in images[shown]]))

    print(f"{len(episodes)} truth episodes, {len(frames)} frames, the cube shown in {int(shown.sum())}; "
          f"its redness in the truth {redness(frames)[cube].mean():.1f}")
    print("| autoencoder | frame PSNR | cube PSNR | cube redness | detector finds the cube |")
    print("|---|---|---|---|---|")
    print(f"| none (the truth) | | | {redness(frames)[cube].mean():.1f} | {found(frames):.0%} |")
    for model, vae in vaes.items():
        back = round_trip(vae, frames)
        print(f"| {model} | {psnr(back, frames):.1f} dB | {psnr(back[cube], frames[cube]):.1f} dB | "
              f"{redness(back)[cube].mean():.1f} | {found(back):.0%} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
