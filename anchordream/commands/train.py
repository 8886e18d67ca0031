"""`anchordream train MANIFEST`: fine-tune the backbone on the seed demos (see stages/train.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def train_command(
    manifest: Annotated[Path, typer.Argument(help="Task manifest (YAML) with a train: section.")],
    restart: Annotated[bool, typer.Option(
        "--restart", help="Drop the checkpoints in train.output and start over.")] = False,
) -> None:
    """Train the backbone (LoRA, or every weight) on pairs of real video + robot-only render of the seed demos.

    On several GPUs: accelerate launch --multi_gpu --num_processes N -m anchordream.cli train MANIFEST
    (FSDP: --config_file plugins/cosmos/accelerate/fsdp.yaml instead of --multi_gpu ...)."""
    from ..pipeline import Pipeline
    from ..stages.train import train

    pipeline = Pipeline.from_manifest(manifest, stages=("train",))   # train.params through the trainer's model
    m = pipeline.manifest
    log = train(pipeline.run_context, restart=restart)
    if not log["main_process"]:   # one of `accelerate launch`'s processes: the main one reports
        return
    out = m.train.output
    if log["started_at"] >= m.train.steps:
        typer.echo(f"already trained: {out} holds step {log['started_at']} of {m.train.steps}; raise "
                   "train.steps to train further or pass --restart")
        return
    resumed = f" (resumed at step {log['started_at']})" if log["started_at"] else ""
    result = log.get("result", "adapter")   # the trainer's: an adapter, or a whole model folder
    typer.echo(f"trained {log['step']}/{m.train.steps} steps{resumed}, loss {log['loss'][-1]:.4f}, "
               f"{log['seconds_per_step']:.2f} s/step -> {result} {out / result} "
               f"(log {out / 'loss.json'}, curve {out / 'loss.png'})")
