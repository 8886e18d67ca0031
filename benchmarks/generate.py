"""Cost of anchoring: the anchored transformer beside the stock one, at the same size.

Prints, per config, the time of one denoising step (two transformer passes: conditional and
unconditional, as with guidance > 1) for the stock CosmosTransformer3DModel, for ours with the
render channels only, and for ours with the render channels and the trajectory tokens; and
the peak memory of one step of each, every model measured in a process of its own (on a GPU:
peak allocated memory). Configs: tiny and mid-size on the CPU; on a GPU also the paper's
setting (2B-sized config, random weights, 189 frames, 3 views tiled 2x2, bf16), with frames
per second of the transformer at 35 steps.

    .venv/bin/python benchmarks/generate.py [--repeats 3] [--skip-2b]
"""

from __future__ import annotations

import argparse
import gc
import json
import resource
import subprocess
import sys
import time

import torch

from anchordream_cosmos.tiny import TINY_TRANSFORMER, TRANSFORMER_2B
from anchordream_cosmos.transformer import AnchoredCosmosTransformer3DModel

MID = dict(TINY_TRANSFORMER, num_attention_heads=8, attention_head_dim=64, num_layers=8, mlp_ratio=4.0,
           text_embed_dim=1024, adaln_lora_dim=64, max_size=(64, 128, 128))

# name, config, latent (T, H, W), text tokens, trajectory tokens, dtype
CPU_CASES = [
    ("tiny  (2 blocks, w32), 9 frames 64x64", TINY_TRANSFORMER, (3, 8, 8), 512, 16, torch.float32),
    ("mid   (8 blocks, w512), 25 frames 256x256", MID, (7, 32, 32), 512, 512, torch.float32),
    ("mid   (8 blocks, w512), 49 frames 256x256", MID, (13, 32, 32), 512, 512, torch.float32),
]
# 189 frames -> 48 latent frames; 3 views of 240x320 tiled 2x2 -> 480x640 -> 60x80 latents
GPU_CASE = ("2B    (28 blocks, w2048), 189 frames, 3 views 2x2 480x640", TRANSFORMER_2B, (48, 60, 80),
            512, 512, torch.bfloat16)


def peak_bytes(device: torch.device) -> int:
    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device)
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def step(model, latents, text, anchored, traj, traj_mask, device):
    """``anchored``: False (stock), "channels" (render channels only) or "full" (+ trajectory)."""
    b, c, t, h, w = latents.shape
    timestep = torch.rand(b, 1, t, 1, 1, device=device, dtype=latents.dtype)
    cond_mask = torch.zeros(b, 1, t, h, w, device=device, dtype=latents.dtype)
    padding = torch.zeros(1, 1, h * 8, w * 8, device=device, dtype=latents.dtype)
    extra = {}
    if anchored:
        extra["anchor_latents"] = latents
    if anchored == "full":
        extra.update(trajectory=traj, trajectory_mask=traj_mask)
    for _ in range(2):  # conditional + unconditional pass
        model(latents, timestep, text, condition_mask=cond_mask, padding_mask=padding, fps=16,
              return_dict=False, **extra)


def inputs(case, device):
    _, cfg, (t, h, w), text_len, traj_len, dtype = case
    gen = torch.Generator().manual_seed(0)
    latents = torch.randn(1, 16, t, h, w, generator=gen).to(device, dtype)
    text = torch.randn(1, text_len, cfg["text_embed_dim"], generator=gen).to(device, dtype)
    traj = torch.randn(1, traj_len, 9, generator=gen).to(device, dtype)
    return latents, text, traj, torch.ones(1, traj_len, device=device, dtype=dtype)


def timed(model, anchored, args, device) -> tuple[float, int]:
    if device.type == "cuda":
        torch.cuda.synchronize()
        torch.cuda.reset_peak_memory_stats(device)
    start = time.perf_counter()
    step(model, *args[:2], anchored, *args[2:], device)
    if device.type == "cuda":
        torch.cuda.synchronize()
    return time.perf_counter() - start, peak_bytes(device)


VARIANTS = (("stock", False), ("render channels", "channels"), ("channels + trajectory", "full"))


def build(case, device, variant):
    from diffusers import CosmosTransformer3DModel

    _, cfg, *_, dtype = case
    torch.manual_seed(0)
    stock = CosmosTransformer3DModel(**cfg).eval()
    model = stock if not variant else AnchoredCosmosTransformer3DModel.from_stock(
        stock, anchor_init="copy", trajectory_length=case[4]).eval()
    # models are built in float32; cast only when the case asks for another dtype
    return model.to(device) if dtype == torch.float32 else model.to(device, dtype)


def run(case, device, repeats):
    """The variants side by side, timed alternately so that load from other processes on a
    shared CPU hits them alike; the best of ``repeats`` is reported."""
    name, *_, dtype = case
    models = [(label, flag, build(case, device, flag)) for label, flag in VARIANTS]
    args = inputs(case, device)
    times: dict[str, list[float]] = {label: [] for label, _ in VARIANTS}
    peaks: dict[str, int] = {}
    with torch.no_grad():
        for _, flag, model in models:
            timed(model, flag, args, device)  # warm-up
        for _ in range(repeats):
            for label, flag, model in models:
                seconds, peak = timed(model, flag, args, device)
                times[label].append(seconds)
                peaks[label] = max(peaks.get(label, 0), peak)
    del models
    gc.collect()
    if device.type == "cuda":
        torch.cuda.empty_cache()
    else:  # a process's peak RSS never goes down: measure each model in a process of its own
        index = CPU_CASES.index(case)
        for label, flag in VARIANTS:
            out = subprocess.run([sys.executable, __file__, "--memory-of", str(index), str(flag)],
                                 capture_output=True, text=True, check=True)
            peaks[label] = json.loads(out.stdout)["peak_rss"]
    mem = "peak allocated" if device.type == "cuda" else "peak RSS of its own process"
    best = {label: min(t) for label, t in times.items()}
    print(f"{name} on {device.type} {str(dtype).removeprefix('torch.')} (best of {repeats}):")
    for label, _ in VARIANTS:
        print(f"  {label:22s} {best[label] * 1e3:9.1f} ms/step  {best[label] / best['stock']:6.3f}x   "
              f"{mem} {peaks[label] / 2**20:7.0f} MiB")
    print("  goal: channels + trajectory <= 1.15x the stock step")
    return best["channels + trajectory"]


def memory_of(index: int, flag: str) -> None:
    """Child process: build one model, run one step, print the peak RSS."""
    case = CPU_CASES[index]
    variant = {"False": False}.get(flag, flag)
    device = torch.device("cpu")
    model = build(case, device, variant)
    with torch.no_grad():
        step(model, *inputs(case, device)[:2], variant, *inputs(case, device)[2:], device)
    print(json.dumps({"peak_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-2b", action="store_true", help="skip the GPU 2B case")
    parser.add_argument("--cpu-only", action="store_true", help="skip the GPU case even with a GPU")
    parser.add_argument("--only", help="run only the CPU cases whose name starts with this (tiny, mid)")
    parser.add_argument("--memory-of", nargs=2, metavar=("CASE", "VARIANT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.memory_of:
        memory_of(int(args.memory_of[0]), args.memory_of[1])
        return
    for case in CPU_CASES:
        if args.only is None or case[0].startswith(args.only):
            run(case, torch.device("cpu"), args.repeats)
    if torch.cuda.is_available() and not (args.skip_2b or args.cpu_only):
        step_time = run(GPU_CASE, torch.device("cuda"), args.repeats)
        print(f"  {torch.cuda.get_device_name()}: 189 frames x 35 steps -> "
              f"{189 / (35 * step_time):.3f} frames/s (transformer only; T5 and VAE excluded)")
    elif not torch.cuda.is_available():
        print("no GPU visible: the 2B / 189-frame / 3-view bf16 case runs only on a GPU")


if __name__ == "__main__":
    main()
