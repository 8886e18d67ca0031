"""`anchordream demo`: the whole pipeline on a demo task, on a CPU, in a few minutes.

A demo task (``--task``) is registered by a plugin (``anchordream_register_demos``): it
writes its inputs (seed dataset, model, manifest) into ``--out``; this command then runs
expand -> render -> generate -> write on them, prints the summary, reads the dataset back
with the lerobot reader, as a user's training would, and writes the run's page
(``report.html``, see report.py). ``piper`` (the core, the default):
scripted PiPER seeds and a tiny random model, the plumbing alone; ``lift`` (the robosuite
plugin): freshly recorded robosuite Lift seeds and the model trained here from scratch
(``models/lift``: it paints the scene, the robot and, coarsely, the cube at the gripper; see its README). Running it again reuses what is up to date.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from ..errors import AnchorDreamError


def demo_command(
    task: Annotated[str, typer.Option("--task", help="Demo task: lift (robosuite, a trained model) or piper "
                                                     "(the plumbing, a random model); `anchordream plugins` "
                                                     "lists the demos installed.")] = "piper",
    out: Annotated[Path | None, typer.Option("--out", help="Folder for the demo's inputs and outputs "
                                                           "(default demo-output/<task>).")] = None,
    seeds: Annotated[int, typer.Option(help="Seed demos to write.")] = 3,
    per_seed: Annotated[int, typer.Option(help="New trajectories per seed demo.")] = 2,
) -> None:
    """Run the whole pipeline on a demo task (default: PiPER, the plumbing with a random model)."""
    from ..pipeline import Pipeline
    from ..plugins import get_manager
    from ..report import write_report
    from .synthesize import summary_table

    console = Console()
    manager = get_manager()
    if seeds < 1 or per_seed < 1:
        raise AnchorDreamError("--seeds and --per-seed must be at least 1")
    # an unknown task is an error listing the known ones; one whose packages are missing names them
    prepare = manager.get("demo", task).load()
    out = out or Path("demo-output") / task
    out.mkdir(parents=True, exist_ok=True)
    manifest = prepare(out, seeds=seeds, per_seed=per_seed, console=console)

    pipeline = Pipeline.from_manifest(manifest)
    done = pipeline.run()
    console.print(summary_table(pipeline, done))

    dataset_dir = pipeline.out / "dataset"
    reader = manager.create("dataset_reader", "lerobot",
                            cameras={c.name: f"observation.images.{c.name}" for c in pipeline.run_context.cameras})
    episodes = reader.read(dataset_dir)
    videos = reader.read_videos(dataset_dir, [0])[0]
    console.print(f"LeRobot reads {dataset_dir}: {len(episodes)} episodes, {sum(len(e) for e in episodes)} frames, "
                  f"cameras {', '.join(f'{c} {v.shape[2]}x{v.shape[1]}' for c, v in videos.items())}, "
                  f"robot {episodes[0].embodiment!r}, task {episodes[0].task!r}")
    first = sorted((pipeline.out / "generated").glob("*.png"))[:1]
    report = write_report(pipeline.out)
    console.print(f"look at: {report.path} (the run's page: videos, expansion, timings), "
                  f"{pipeline.out / 'expand' / 'paths.png'} (expanded paths)"
                  + (f", {first[0]} (render | generated)" if first else ""))
