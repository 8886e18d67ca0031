"""float32 against bf16 autocast: a full training step of a trained model, through the project's trainer.

Builds :class:`~anchordream_cosmos.training.CosmosTrainer` twice on the same model folder (by
default the Lift demo's: 6 blocks, width 128, transformer patch 2), the same random 96x96
episodes and the same settings as its training (``train.params.mode: full``, batch 4, 9-frame
windows, latents cached), once with ``mixed_precision: no`` and once with ``bf16``, and times
their steps in turn (a warm-up each, then ``--repeats`` pairs), on the CPU unless a GPU is
seen. It prints each one's median step, their ratio pair by pair, and how far bf16's loss on
the first batch is from float32's (the same weights, batch and noise: what the rounding alone
changes). On a CPU, bf16 pays only where the CPU has bf16 instructions (AVX512-BF16, AMX);
the flags line says which this one has.

    .venv/bin/python benchmarks/precision.py [--model FOLDER] [--repeats 8] [--batch 4] [--window 9]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from anchordream_cosmos.backbone import CosmosBackbone
from anchordream_cosmos.train_params import TrainParams
from anchordream_cosmos.training import CosmosTrainer, TrainSettings
from anchordream_cosmos.training.objective import velocity_loss

from anchordream.stages.training_data import TrainingEpisode


def cpu_bf16_flags() -> str:
    """The CPU's bf16 instruction sets, as /proc/cpuinfo names them (Linux), or 'unknown'."""
    try:
        flags = next(line for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("flags"))
    except (OSError, StopIteration):
        return "unknown"
    found = [f for f in ("avx512_bf16", "amx_bf16") if f in flags.split()]
    return ", ".join(found) or "none"


def trainer(model: Path, output: Path, precision: str, batch: int, window: int, size: int, device: str):
    backbone = CosmosBackbone(None, model=model, device=device, dtype="float32", trajectory_length=64)
    rng = np.random.default_rng(0)
    length = window + 8
    episodes = [TrainingEpisode(f"ep{i}", rng.integers(0, 256, (length, size, size, 3), dtype=np.uint8),
                                rng.integers(0, 256, (length, size, size, 3), dtype=np.uint8),
                                rng.normal(size=(length, 8)).astype(np.float32), "pick up the cube", 16.0)
                for i in range(2)]
    params = TrainParams(mode="full", latent_cache=True, window_stride=4, mixed_precision=precision,
                         gradient_checkpointing=False)
    settings = TrainSettings(steps=1, learning_rate=1e-4, batch_size=batch, lora_rank=16, lora_alpha=16,
                             window=window, condition_frames=1, params=params)
    return CosmosTrainer(backbone, episodes, settings, output)


def main() -> None:
    from anchordream_robosuite.demo import model_folder

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=None, help="a trained model folder (default: the Lift demo's)")
    parser.add_argument("--repeats", type=int, default=8)
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument("--window", type=int, default=9)
    parser.add_argument("--size", type=int, default=96, help="frame side in pixels")
    args = parser.parse_args()
    model = args.model or model_folder()
    device = "cuda" if torch.cuda.is_available() else "cpu"
    with tempfile.TemporaryDirectory() as folder:
        trainers = {p: trainer(model, Path(folder) / p, p, args.batch, args.window, args.size, device)
                    for p in ("no", "bf16")}
        first = trainers["no"].sample_batch(0)
        with torch.no_grad():
            losses = {p: float(velocity_loss(t, first)) for p, t in trainers.items()}
        times = {p: [] for p in trainers}
        for step in range(args.repeats + 1):   # the first pair warms up
            for p, t in trainers.items():
                began = time.perf_counter()
                t.train_step(t.sample_batch(step))
                if device == "cuda":
                    torch.cuda.synchronize()
                if step:
                    times[p].append(time.perf_counter() - began)
    ratios = [a / b for a, b in zip(times["no"], times["bf16"])]
    print(f"{model} on {device} ({torch.get_num_threads()} threads; CPU bf16 instructions: {cpu_bf16_flags()}), "
          f"batch {args.batch}, {args.window} frames {args.size}x{args.size}, {args.repeats} steps each, in turn:")
    for p, label in (("no", "float32"), ("bf16", "bf16 autocast")):
        print(f"  {label:14s} median {statistics.median(times[p]):.3f} s/step  (min {min(times[p]):.3f}, "
              f"max {max(times[p]):.3f})")
    print(f"  float32 / bf16 per pair: median {statistics.median(ratios):.2f}x (min {min(ratios):.2f}, "
          f"max {max(ratios):.2f})")
    print(f"  loss on the same first batch: float32 {losses['no']:.5f}, bf16 {losses['bf16']:.5f} "
          f"(relative difference {abs(losses['bf16'] - losses['no']) / losses['no']:.2%})")


if __name__ == "__main__":
    main()
