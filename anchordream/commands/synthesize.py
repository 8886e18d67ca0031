"""`anchordream synthesize MANIFEST`: the whole of Algorithm 1, resumable (see pipeline.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table


def summary_table(pipeline, done: dict) -> Table:
    """One row per stage: what it did, how long it took (from pipeline.json)."""
    table = Table(title=f"{pipeline.manifest.name}: {pipeline.out}")
    for col in ("stage", "result", "seconds"):
        table.add_column(col)
    stages = pipeline.record.get("stages", {})
    for stage, result in done.items():
        entry = stages.get(stage, {})
        if isinstance(result, str):
            text = result
        elif stage == "expand":
            text = f"{entry.get('accepted')} of {entry.get('generated')} trajectories accepted"
        elif stage == "render":
            text = f"{entry.get('videos')} robot-only videos ({entry.get('rendered_now')} rendered, " \
                   f"{entry.get('reused')} reused)" + (
                f", {len(entry['warnings'])} warning(s)" if entry.get("warnings") else "")
        elif stage == "generate":
            text = f"{entry.get('generated_now')} videos generated, {entry.get('reused')} reused"
            if entry.get("consistency"):
                c = entry["consistency"]
                text += f"; consistency score median {c['median']:.3f}, min {c['min']:.3f} ({c['plot']})"
        else:
            text = f"{entry.get('episodes')} episodes -> {entry.get('dataset')}"
            if entry.get("dropped"):
                text += f"; {len(entry['dropped'])} dropped (consistency score below min_score)"
        table.add_row(stage, text, f"{entry.get('seconds', 0):.1f}")
    return table


def dropped_text(dropped: list[dict], min_score: float) -> str:
    """The episodes the consistency filter left out, in one line (ids and scores, lowest first)."""
    from ..consistency.filtering import Selection

    return Selection(min_score, {}, list(dropped)).summary()


def synthesize_command(
    manifest: Annotated[Path, typer.Argument(help="Task manifest (YAML).")],
    stages: Annotated[str, typer.Option(
        help="Comma-separated stages to run: expand, render, generate, write.")] = "expand,render,generate,write",
    force: Annotated[bool, typer.Option("--force", help="Re-run stages even if up to date.")] = False,
) -> None:
    """Expand, render, generate and write the synthetic dataset; up-to-date stages are skipped.

    What the backbone can tell from its configuration (the render size and window against
    the model) is checked before the first stage starts. At the end it writes the run's
    page, OUTPUT/report.html (see `anchordream report`).
    """
    from ..pipeline import Pipeline
    from ..report import write_report
    from .report import print_report

    chosen = tuple(s.strip() for s in stages.split(",") if s.strip())
    pipeline = Pipeline.from_manifest(manifest, stages=chosen)
    done = pipeline.run(chosen, force=force)
    Console().print(summary_table(pipeline, done))
    dropped = pipeline.record.get("stages", {}).get("write", {}).get("dropped")
    if "write" in done and dropped is not None:
        print(f"consistency filter: {dropped_text(dropped, pipeline.manifest.consistency.min_score)}")
    print_report(write_report(pipeline.out))
