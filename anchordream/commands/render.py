"""`anchordream render MANIFEST`: robot-only videos of every trajectory of a task.

Trajectories come from ``<output>/trajectories/`` (what the expansion stage writes) or,
when that folder does not exist, from the seed dataset through the manifest's
``dataset_reader``. Each trajectory becomes ``<output>/renders/<id>.mp4`` (all cameras
tiled) and ``<id>.png`` (a contact sheet); ``render_report.json`` lists every file, the
robot's image coverage per camera, and a warning for each camera that never sees the
robot. Trajectories are rendered in parallel through the manifest's executor; each worker
process builds the renderer once and, on a CPU, renders with its share of the cores
(Mesa's llvmpipe would otherwise run every worker on all of them).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import typer

from ..camera import CameraSpec, resolve_cameras
from ..errors import AnchorDreamError
from ..trajectory import Trajectory, load_trajectories

REPORT = "render_report.json"


@dataclass
class RenderJob:
    """Everything a worker process needs to render one trajectory (picklable)."""

    trajectory: Trajectory
    cameras: list[CameraSpec]
    out_dir: Path
    renderer: str
    renderer_params: dict[str, Any] = field(default_factory=dict)
    embodiment: str = ""
    embodiment_params: dict[str, Any] = field(default_factory=dict)
    quality: str = "high"
    #: llvmpipe rasteriser threads for the worker (None: Mesa's default, all cores)
    render_threads: int | None = None


_renderers: dict[str, Any] = {}


def _renderer_for(job: RenderJob):
    key = json.dumps([job.renderer, job.renderer_params, job.embodiment, job.embodiment_params],
                     sort_keys=True, default=str)
    if key not in _renderers:
        import anchordream

        robot = anchordream.embodiment(job.embodiment, **job.embodiment_params)
        _renderers[key] = anchordream.renderer(job.renderer, robot, **job.renderer_params)
    return _renderers[key]


def render_job(job: RenderJob) -> dict[str, Any]:
    """Render one trajectory to mp4 + contact sheet; returns its report entry."""
    from ..video import contact_sheet, write_video

    if job.render_threads is not None:
        from ..gl import limit_render_threads

        limit_render_threads(job.render_threads)
    result = _renderer_for(job).render(job.trajectory, job.cameras)
    frames = result.tiled()
    traj = job.trajectory
    video = write_video(job.out_dir / f"{traj.id}.mp4", frames, traj.fps, quality=job.quality)
    sheet = contact_sheet(frames, job.out_dir / f"{traj.id}.png", title=f"{traj.id} ({result.renderer})")
    cameras = {name: {"mean_coverage": float(v.coverage.mean()),
                      "frames_with_robot": int(v.mask.any(axis=(1, 2)).sum())}
               for name, v in result.views.items()}
    warnings = [f"camera {name!r} sees none of the robot in trajectory {traj.id!r}; check its pose "
                "(OpenCV axes: z forward, y down) and that it looks at the robot"
                for name in result.blind_cameras()]
    return {"id": traj.id, "frames": len(traj), "fps": traj.fps, "video": video.name,
            "contact_sheet": sheet.name, "cameras": cameras, "warnings": warnings}


def worker_render_threads(executor, jobs: int) -> int | None:
    """Rasteriser threads per worker: the cores shared out among the processes that run."""
    processes = min(getattr(executor, "workers", 1) or 1, jobs)
    if processes <= 1:
        return None
    return max(1, (os.cpu_count() or 1) // processes)


def trajectories_for(manifest) -> tuple[list[Trajectory], str]:
    """The expanded trajectories if the expansion stage ran, else the seed demos."""
    folder = manifest.output.path / "trajectories"
    if folder.is_dir():
        trajectories = load_trajectories(folder)
        if not trajectories:
            raise AnchorDreamError(f"{folder} holds no trajectory files; run `anchordream expand` "
                                   "again or remove the folder to render the seed demos")
        return trajectories, str(folder)
    import anchordream

    reader = anchordream.dataset_reader(manifest.seed.reader, **manifest.seed.params)
    trajectories = list(reader.read(manifest.seed.path))
    if manifest.seed.episodes is not None:
        known = len(trajectories)
        bad = [i for i in manifest.seed.episodes if not 0 <= i < known]
        if bad:
            raise AnchorDreamError(f"seed.episodes {bad} out of range: the dataset has {known} episodes")
        trajectories = [trajectories[i] for i in manifest.seed.episodes]
    if not trajectories:
        raise AnchorDreamError(f"the seed dataset {manifest.seed.path} has no episodes to render")
    return trajectories, str(manifest.seed.path)


def render_manifest(manifest) -> dict[str, Any]:
    """Render every trajectory of ``manifest``; writes the files and returns the report."""
    import anchordream

    robot = anchordream.embodiment(manifest.embodiment.name, **manifest.embodiment.params)
    cameras = resolve_cameras(manifest.cameras, robot.default_cameras)
    trajectories, source = trajectories_for(manifest)
    out_dir = manifest.output.path / "renders"
    out_dir.mkdir(parents=True, exist_ok=True)
    executor = anchordream.executor(manifest.execution.executor, **manifest.executor_params())
    jobs = [RenderJob(t, cameras, out_dir, manifest.render.renderer, dict(manifest.render.params),
                      manifest.embodiment.name, dict(manifest.embodiment.params),
                      render_threads=worker_render_threads(executor, len(trajectories)))
            for t in trajectories]
    entries = executor.map(render_job, jobs, description="rendering")
    report = {
        "renderer": manifest.render.renderer, "embodiment": manifest.embodiment.name,
        "source": source, "cameras": [c.name for c in cameras], "trajectories": entries,
        "warnings": [w for e in entries for w in e["warnings"]],
    }
    tmp = out_dir / f".{REPORT}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(report, indent=2))
    tmp.replace(out_dir / REPORT)
    return report


def render_command(
    manifest: Annotated[Path, typer.Argument(help="Task manifest (YAML).")],
) -> None:
    """Render the robot alone along every trajectory: mp4 per trajectory, contact sheets, report."""
    from rich.console import Console

    from ..manifest import load_manifest

    m = load_manifest(manifest)
    report = render_manifest(m)
    console = Console(stderr=True)
    for warning in report["warnings"]:
        console.print(f"[yellow]warning:[/] {warning}", highlight=False, soft_wrap=True)
    out = m.output.path / "renders"
    print(f"rendered {len(report['trajectories'])} trajectories x {len(report['cameras'])} cameras "
          f"with {report['renderer']} -> {out} (report: {out / REPORT})")
