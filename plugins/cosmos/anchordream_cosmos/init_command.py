"""``anchordream-cosmos-init MANIFEST OUT``: a model folder to train from scratch on a run's own data.

The autoencoder is fitted to the real frames of the manifest's training pairs (each seed's real
video, tiled as training tiles it), a subsample of at most ``--max-frames``: they are what it
decodes, since a generated video is only ever a real video's latents. The render only conditions
(the transformer reads its latents), so ``--autoencoder-frames real+render`` (what every model
before 2026-12-25 was fitted to) adds as many render frames, which can cost the real frames what
the model must paint. On Lift with the key-state ghost drawn into the renders (a blue robot at the
grasp), the PCA spent components on the blue. On the truth frames of 50 held-out trajectories,
the cube's redness (R - (G + B) / 2 inside its segmentation; the truth's 64) and the frames' PSNR
through each fit: real + plain renders 55 and 42.0 dB; real + ghosted renders 16 and 36.6 dB, so
no model on those latents could paint a red cube; real frames alone 57 and 42.1 dB (fitted to
those frames), the ghosted renders then at 25.5 dB. The reconstruction PSNR on the real and the
render frames is printed, since it bounds what any model on its latents can draw. The folder
(:func:`~.scratch.build_scratch_model`) is written atomically; the manifest's ``backbone.model``
may already name it (its files are not checked here), so one manifest serves this command,
``anchordream train`` (``train.params.mode: full``) and generation.

The trajectory embedder takes ``--trajectory-features`` (default ``rotation_6d``: continuous in
a top-down grasp, where a quaternion flips sign; ``anchordream.generation.features``),
standardised by the seeds' own mean and spread per feature (``trajectory_embedder``:
``standardisation``), unless ``--raw-trajectory-features``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from anchordream.errors import AnchorDreamError
from anchordream.generation.features import FEATURE_MODES

#: ``--autoencoder-frames``: the frames the patch autoencoder is fitted to
AUTOENCODER_FRAMES = ("real", "real+render")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="anchordream-cosmos-init",
                                     description="Build a Cosmos-Predict2-style model folder to train from scratch "
                                                 "(train.params.mode: full) on the manifest's seed demos.")
    parser.add_argument("manifest", type=Path, help="task manifest whose seed demos the autoencoder is fitted to")
    parser.add_argument("out", type=Path, help="the model folder to write (must not exist)")
    parser.add_argument("--patch-size", type=_positive, default=4, help="autoencoder patch side, pixels")
    parser.add_argument("--z-dim", type=_positive, default=16, help="latent channels")
    parser.add_argument("--latent-scale", choices=("global", "channel"), default="global",
                        help="one std for every latent channel (default: detail stays small beside brightness) "
                             "or a std per channel (whitened)")
    parser.add_argument("--autoencoder-frames", choices=AUTOENCODER_FRAMES, default="real",
                        help="what the autoencoder is fitted to: the real frames (default: what it decodes) or "
                             "the real and the render frames (the models before 2026-12-25)")
    parser.add_argument("--layers", type=_positive, default=6, help="transformer blocks")
    parser.add_argument("--heads", type=_positive, default=4, help="attention heads")
    parser.add_argument("--head-dim", type=_positive, default=32, help="width per head (width = heads x this)")
    parser.add_argument("--transformer-patch", type=_positive, default=2,
                        help="latent pixels per transformer patch side")
    parser.add_argument("--temporal-patch", type=_positive, default=1,
                        help="latent frames per transformer token (windows must then be a multiple of it: "
                             "p times fewer tokens, so a window can span a whole episode)")
    parser.add_argument("--no-render", action="store_true", help="no render channels (the 'no render' ablation)")
    parser.add_argument("--no-trajectory", action="store_true",
                        help="no trajectory embedder (the 'no trajectory tokens' ablation)")
    parser.add_argument("--trajectory-length", type=_positive, default=64, help="trajectory tokens")
    parser.add_argument("--trajectory-features", choices=sorted(FEATURE_MODES), default="rotation_6d",
                        help="per-step features the trajectory tokens are made of")
    parser.add_argument("--trajectory-summary", type=int, default=0, metavar="STEPS",
                        help="also add the trajectory at this many steps, as one vector, to the timestep "
                             "embedding (every block's adaptive norms); 0: tokens only")
    parser.add_argument("--raw-trajectory-features", action="store_true",
                        help="feed the features as they are (metres, unit rotations), not standardised by the "
                             "seeds' mean and spread")
    parser.add_argument("--max-frames", type=_positive, default=2000,
                        help="real frames (and, with --autoencoder-frames real+render, as many render "
                             "frames) the autoencoder is fitted to")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the weights and the patch sample")
    args = parser.parse_args(argv)
    try:
        report = init_model(args)
    except AnchorDreamError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(report)
    return 0


def init_model(args: argparse.Namespace) -> str:
    """Read the data, fit the autoencoder, write the folder; returns what to print."""
    from anchordream.config import load_manifest
    from anchordream.stages import RunContext
    from anchordream.stages.training_data import training_pairs

    from .patch_autoencoder import check_sizes, fit_patch_autoencoder, reconstruction_psnr
    from .scratch import build_scratch_model
    from .trajectory_embedder import standardisation

    if args.out.exists():
        raise AnchorDreamError(f"{args.out} exists; give a new folder for the model")
    if args.trajectory_summary < 0 or (args.trajectory_summary and args.no_trajectory):
        raise AnchorDreamError(f"--trajectory-summary {args.trajectory_summary}: give 0 or more steps, and 0 with "
                               "--no-trajectory (the summary is part of the trajectory conditioning)")
    check_sizes(args.patch_size, args.z_dim)   # before the minutes of reading and rendering the seeds
    manifest = load_manifest(args.manifest, check_files=False)   # backbone.model may be OUT, not yet made
    if not manifest.seed.path.exists():
        raise AnchorDreamError(f"{args.manifest}: seed.path {manifest.seed.path} not found; give the seed dataset")
    pairs = training_pairs(RunContext.from_manifest(manifest), args.trajectory_features)
    real, render = _subsample(pairs, args.max_frames)
    fitted = [real] if args.autoencoder_frames == "real" else [real, render]
    autoencoder = fit_patch_autoencoder(fitted, patch_size=args.patch_size, z_dim=args.z_dim,
                                        seed=args.seed, scale=args.latent_scale)
    psnr = {kind: reconstruction_psnr(autoencoder, frames) for kind, frames in (("real", real), ("render", render))}
    patch = (args.temporal_patch, args.transformer_patch, args.transformer_patch)
    stats = None if args.raw_trajectory_features else standardisation([s.features for s in pairs.summaries])
    build_scratch_model(args.out, autoencoder, layers=args.layers, heads=args.heads, head_dim=args.head_dim,
                        patch=patch, anchored=not args.no_render,
                        trajectory_length=0 if args.no_trajectory else args.trajectory_length,
                        trajectory_features=args.trajectory_features, standardisation=stats,
                        trajectory_summary=args.trajectory_summary, seed=args.seed)
    width = args.heads * args.head_dim
    return (f"autoencoder, fitted to the {args.autoencoder_frames} frames: {args.patch_size}x{args.patch_size} "
            f"patches -> {args.z_dim} channels, PSNR "
            f"{psnr['real']:.1f} dB on {len(real)} real frames, {psnr['render']:.1f} dB on {len(render)} render "
            f"frames\nmodel: {args.layers} blocks of width {width}, transformer patch {'x'.join(map(str, patch))}, "
            f"{'no render' if args.no_render else 'anchored on the render'}, "
            f"{'no trajectory tokens' if args.no_trajectory else f'{args.trajectory_length} trajectory tokens'}"
            f"{'' if args.no_trajectory else f' of {args.trajectory_features} features' + ('' if stats else ' (raw)')}"
            f"{f', summary of {args.trajectory_summary} steps' if args.trajectory_summary else ''} "
            f"-> {args.out}\nnext: backbone.model: {args.out}, train.params.mode: full, then anchordream train")


def _subsample(pairs, max_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Every k-th frame of every episode, real and render, k the smallest that keeps at most
    ``max_frames`` of each; the episodes are read one at a time."""
    total = sum(s.length for s in pairs.summaries)
    every = -(-total // max_frames)
    real, render = [], []
    for episode in pairs:
        real.append(episode.real[::every].copy())
        render.append(episode.render[::every].copy())
    sizes = {frames.shape[1:] for frames in real}
    if len(sizes) > 1:
        raise AnchorDreamError(f"the seed videos differ in size ({sorted(sizes)}); record (or resize) every "
                               "episode alike")
    return np.concatenate(real)[:max_frames], np.concatenate(render)[:max_frames]


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} is not a positive whole number")
    return value


if __name__ == "__main__":
    sys.exit(main())
