"""`anchordream consistency train|score MANIFEST`: the robot segmenter that scores generated
videos against their renders (see anchordream/consistency/)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(help="Score generated videos against their renders: which generated demos to trust.",
                  no_args_is_help=True)

#: what training the segmenter uses: the seeds, the robot, the renderer, the segmenter
TRAIN_KINDS = {"dataset_reader", "embodiment", "renderer", "segmenter"}


@app.command("train")
def train_command(
    manifest: Annotated[Path, typer.Argument(help="Task manifest (YAML) with consistency.segmenter set.")],
    restart: Annotated[bool, typer.Option(
        "--restart", help="Drop the segmenter's checkpoints and start over.")] = False,
) -> None:
    """Train the robot segmenter on the seed demos' real frames, labelled by the render of each one's trajectory.

    Resumes from the latest checkpoint in consistency.segmenter; its settings are consistency.params."""
    from ..config import validate_manifest
    from ..consistency.labels import labelled_frames
    from ..consistency.segmenters import build_segmenter
    from ..lock import OutputLock
    from ..progress import progress_bar
    from ..stages.context import RunContext

    m = validate_manifest(manifest, kinds=TRAIN_KINDS)
    folder = m.consistency.segmenter
    if folder is None:
        from ..errors import AnchorDreamError

        raise AnchorDreamError(f"{manifest}: consistency.segmenter is not set; give the folder to write the robot "
                               "segmenter to (consistency: {segmenter: segmenter})")
    segmenter = build_segmenter(m.consistency.name, m.consistency.params)
    run = RunContext.from_manifest(m)
    folder.mkdir(parents=True, exist_ok=True)
    with OutputLock(folder), progress_bar("training the segmenter", None) as advance:
        log = segmenter.train(lambda: labelled_frames(run), folder, restart=restart,
                              progress=lambda step, loss: advance())
    held = f", IoU {log['holdout_iou']:.3f} on the held-out seed frames" if log["holdout_iou"] is not None else ""
    if log["started_at"] >= log["step"]:
        typer.echo(f"already trained: {folder} holds step {log['step']}{held}; raise consistency.params.steps "
                   "to train further or pass --restart")
        return
    resumed = f" (resumed at step {log['started_at']})" if log["started_at"] else ""
    typer.echo(f"trained to step {log['step']}{resumed}, loss {log['loss'][-1]:.4f}{held}, "
               f"{log['seconds_per_step']:.2f} s/step -> {folder}")


@app.command("score")
def score_command(
    manifest: Annotated[Path, typer.Argument(help="Task manifest (YAML) with consistency.segmenter set.")],
) -> None:
    """Score the run's generated videos not scored by this segmenter yet; plot the scores.

    The scores go into generated/index.json, the histogram into generated/consistency.png; the
    generate stage does the same for the videos it makes."""
    from ..config import validate_manifest
    from ..consistency.filtering import Selection
    from ..fingerprints import HASHES, ContentHashes
    from ..lock import OutputLock
    from ..stages.context import RunContext
    from ..stages.generate import rescore

    m = validate_manifest(manifest, kinds={"embodiment"})
    run = RunContext.from_manifest(m)
    with OutputLock(run.out):
        result = rescore(run, ContentHashes(run.out / HASHES))
    scores = {i: s["score"] for i, s in result["scores"].items()}
    if not scores:
        typer.echo(f"no generated videos in {run.out / 'generated'} to score")
        return
    values = sorted(scores.values())
    typer.echo(f"scored {len(scores)} videos ({result['scored_now']} now): worst window's robot IoU median "
               f"{values[len(values) // 2]:.3f}, min {values[0]:.3f}, max {values[-1]:.3f} -> {result['plot']}")
    if m.consistency.min_score is not None:
        selection = Selection(m.consistency.min_score, {i: {"consistency": s} for i, s in result["scores"].items()})
        for i in scores:
            selection.keeps(i)
        typer.echo(f"with min_score {m.consistency.min_score:g}: {selection.summary()}")
