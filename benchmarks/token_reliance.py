"""Does a trained model read its trajectory tokens? Its first-window loss with own tokens against another's.

On the training seeds of a train manifest, batches of the generation's first window (start 0,
no conditioning frame) are denoised with each sample's own trajectory tokens and with the
next seed episode's tokens (its own first window's), the same latents, noise and sigma
(:func:`anchordream_cosmos.training.token_reliance.token_reliance`). Prints the mean losses,
their paired difference with a bootstrap 95% interval, its share of the loss and on how many
batches another trajectory's tokens made it worse; a model that ignores its tokens prints a
difference of exactly 0. With object masks (``train.params.object_weight``) the same on the
objects' latent positions alone: where the tokens place the cube, swapping them costs most there.
Minutes on a CPU, against most of an hour for the tokens-swapped
generation that benchmarks/validity.py measures the same question with.

    .venv/bin/python benchmarks/token_reliance.py TRAIN_MANIFEST [--model FOLDER] [--batches 60] [--json OUT]

``--model`` measures that model folder (a training's ``train.output/model``) instead of the
manifest's ``backbone.model``. The manifest's latent cache (``train.output/latents``) is read
where it is (an episode it lacks is encoded into a scratch folder); nothing of its training run
(checkpoints, loss log, cache) is touched.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("manifest", type=Path, help="a manifest with a train: section (the model's own training's)")
    parser.add_argument("--model", type=Path, default=None, help="model folder to measure (default: backbone.model)")
    parser.add_argument("--batches", type=int, default=60, help="batches of train.batch_size first windows")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args(argv)
    if args.batches < 1:
        parser.error(f"--batches must be 1 or more, got {args.batches}")
    from anchordream.errors import AnchorDreamError

    try:
        # the paths first: a wrong one is told before the seconds of importing torch and diffusers
        if not args.manifest.is_file():
            raise AnchorDreamError(f"no manifest at {args.manifest}; give a train manifest's path")
        if args.model is not None and not (args.model / "model_index.json").is_file():
            raise AnchorDreamError(f"--model {args.model} is not a model folder (no model_index.json); give a "
                                   "training's train.output/model")
        from anchordream.config import load_manifest
        from anchordream.stages import RunContext
        from anchordream_cosmos.training import build_trainer
        from anchordream_cosmos.training.token_reliance import token_reliance

        manifest = load_manifest(args.manifest)
        if manifest.train is None:
            raise AnchorDreamError(f"{args.manifest} has no train: section; give the model's training manifest")
        with tempfile.TemporaryDirectory(prefix="token-reliance-") as scratch:
            # a scratch train.output (no checkpoint to resume) that reads the run's latent cache,
            # file by file, so that whatever is missing is encoded here and not into the run's folder
            output = Path(scratch) / "train"
            (output / "latents").mkdir(parents=True)
            for cached in (Path(manifest.train.output) / "latents").glob("*.safetensors"):
                (output / "latents" / cached.name).symlink_to(cached.resolve())
            backbone = manifest.backbone.model_copy(
                update={"model": args.model.resolve()} if args.model is not None else {})
            manifest = manifest.model_copy(update={"train": manifest.train.model_copy(update={"output": output}),
                                                   "backbone": backbone})
            trainer = build_trainer(RunContext.from_manifest(manifest))
            figures = token_reliance(trainer, args.batches)
    except AnchorDreamError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    figures["model"] = str(backbone.model)
    print(f"model {figures['model']}: first-window loss {sum(figures['own']) / len(figures['own']):.4f} with its "
          f"own trajectory tokens, {sum(figures['other']) / len(figures['other']):.4f} with another's: "
          f"{figures['difference']:+.4f} [{figures['low']:+.4f}, {figures['high']:+.4f}] "
          f"({figures['relative']:+.2%}), worse on {figures['worse']} of {figures['batches']} batches")
    if "objects" in figures:
        cube = figures["objects"]
        print(f"on the objects' latent positions alone: {sum(cube['own']) / len(cube['own']):.4f} with its own, "
              f"{sum(cube['other']) / len(cube['other']):.4f} with another's: {cube['difference']:+.4f} "
              f"[{cube['low']:+.4f}, {cube['high']:+.4f}] ({cube['relative']:+.2%}), worse on {cube['worse']} "
              f"of {figures['batches']} batches")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
