"""`anchordream train MANIFEST`: LoRA fine-tuning of the backbone on the seed demos.

Pairs each seed episode's real camera videos with a robot-only render of the same joint
trajectory and fine-tunes the backbone (see ``anchordream_cosmos.train``). Checkpoints go
to ``train.output``; a run that finds checkpoints there continues from the latest one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..errors import AnchorDreamError


def train_command(
    manifest: Annotated[Path, typer.Argument(help="Task manifest (YAML) with a train: section.")],
    restart: Annotated[bool, typer.Option(
        "--restart", help="Drop the checkpoints in train.output and start over.")] = False,
) -> None:
    """Fine-tune the backbone (LoRA) on pairs of real video + robot-only render of the seed demos."""
    from ..manifest import check_plugins, load_manifest

    m = load_manifest(manifest)
    if m.train is None:
        raise AnchorDreamError(f"{manifest} has no train: section; add one (steps, learning_rate, output, ...)")
    if m.backbone.model is None:
        raise AnchorDreamError(f"{manifest}: backbone.model is not set; give the local model folder to fine-tune")
    check_plugins(m)  # includes the trainer registered under the backbone's name, and train.params
    from ..plugins import get_manager

    trainer = get_manager().get("trainer", m.backbone.name).load()(m, restart=restart)
    start = trainer.step
    log = trainer.run()
    out = m.train.output
    if start >= m.train.steps:
        typer.echo(f"already trained: {out} holds step {start} of {m.train.steps}; raise train.steps to "
                   "train further or pass --restart")
        return
    resumed = f" (resumed at step {start})" if start else ""
    typer.echo(f"trained {trainer.step}/{m.train.steps} steps{resumed}, loss {log['loss'][-1]:.4f}, "
               f"{log['seconds_per_step']:.2f} s/step -> adapter {out / 'adapter'} "
               f"(log {out / 'loss.json'}, curve {out / 'loss.png'})")
