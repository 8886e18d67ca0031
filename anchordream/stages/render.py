"""The render stage: robot-only videos of every trajectory of a task.

Trajectories come from ``<output>/trajectories/`` (what the expansion stage writes) or,
when that folder does not exist, from the seed demos (:func:`~anchordream.stages.seeds.read_seeds`).
Each trajectory becomes ``<output>/renders/<id>.mp4`` (all cameras
tiled by the run's layout), ``<id>.png`` (a contact sheet) and ``masks/<id>.safetensors`` (the
robot's mask, tiled alike: :mod:`anchordream.robot_masks`); ``render_report.json`` lists every file, the
robot's image coverage per camera, and a warning for each camera that never sees the
robot. Trajectories are rendered in parallel through the manifest's executor; each worker
process builds the renderer once and, on a CPU, renders with its share of the cores
(Mesa's llvmpipe would otherwise run every worker on all of them).

A render is kept while its key stays: the trajectory's joints, gripper, fps and robot
(:func:`~anchordream.fingerprints.trajectory_key`) and the render settings (renderer, its
parameters and version, cameras, tile mode, the robot's files). The worker writes
``index/<id>.json`` (the key and the report entry) after the video and the sheet, so a
killed run resumes per trajectory; outputs of trajectories that are gone are removed.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import atomic
from ..camera import CameraSpec
from ..errors import AnchorDreamError
from ..fingerprints import HASHES, ContentHashes, digest, embodiment_key, trajectory_key
from ..plugins import get_manager
from ..robot_masks import FOLDER as MASKS
from ..robot_masks import mask_path, write_mask
from ..tiling import TileLayout, tile
from ..trajectory import Trajectory, load_trajectories
from .seeds import read_seeds

REPORT = "render_report.json"
RENDERS = "renders"
#: per trajectory, the key its render was made under and its report entry
INDEX = "index"


@dataclass
class RenderJob:
    """Everything a worker process needs to render one trajectory (picklable)."""

    trajectory: Trajectory
    cameras: list[CameraSpec]
    layout: TileLayout
    out_dir: Path
    renderer: str
    embodiment: Any
    renderer_params: dict[str, Any] = field(default_factory=dict)
    quality: str = "high"
    #: llvmpipe rasteriser threads for the worker (None: Mesa's default, all cores)
    render_threads: int | None = None
    #: the key the render is recorded under (see :func:`render`); one without is never reused
    key: str = ""


_renderers: dict[str, Any] = {}


def _renderer_for(job: RenderJob):
    # a worker renders many trajectories: load the robot's meshes into the engine once
    robot = job.embodiment
    key = json.dumps([job.renderer, job.renderer_params, robot.name, str(robot.source), str(robot.urdf_path)],
                     sort_keys=True, default=str)
    if key not in _renderers:
        _renderers[key] = get_manager().create("renderer", job.renderer, robot, **job.renderer_params)
    return _renderers[key]


def render_job(job: RenderJob) -> dict[str, Any]:
    """Render one trajectory to mp4 + contact sheet; returns its report entry."""
    from ..video import contact_sheet, write_video

    if job.render_threads is not None:
        from ..gl import limit_render_threads

        limit_render_threads(job.render_threads)
    result = _renderer_for(job).render(job.trajectory, job.cameras)
    frames = tile([result[c.name].rgb for c in job.cameras], job.layout)
    traj = job.trajectory
    video = write_video(job.out_dir / f"{traj.id}.mp4", frames, traj.fps, quality=job.quality)
    sheet = contact_sheet(frames, job.out_dir / f"{traj.id}.png", title=f"{traj.id} ({result.renderer})")
    write_mask(mask_path(job.out_dir, traj.id), tile([result[c.name].mask[..., None] for c in job.cameras],
                                                    job.layout)[..., 0])
    cameras = {name: {"mean_coverage": float(v.coverage.mean()),
                      "frames_with_robot": int(v.mask.any(axis=(1, 2)).sum())}
               for name, v in result.views.items()}
    warnings = [f"camera {name!r} sees none of the robot in trajectory {traj.id!r}; check its pose "
                "(OpenCV axes: z forward, y down) and that it looks at the robot"
                for name in result.blind_cameras()]
    entry = {"id": traj.id, "key": job.key, "frames": len(traj), "fps": traj.fps, "video": video.name,
             "contact_sheet": sheet.name, "cameras": cameras, "warnings": warnings}
    atomic.write_json(job.out_dir / INDEX / f"{traj.id}.json", entry)  # last: the render is complete
    return entry


def worker_render_threads(executor, jobs: int) -> int | None:
    """Rasteriser threads per worker: the cores shared out among the processes that run."""
    processes = min(getattr(executor, "workers", 1) or 1, jobs)
    if processes <= 1:
        return None
    return max(1, (os.cpu_count() or 1) // processes)


def trajectories(run) -> tuple[list[Trajectory], str]:
    """The expanded trajectories if the expansion stage ran, else the seed demos; and where from."""
    folder = run.out / "trajectories"
    if folder.is_dir():
        found = load_trajectories(folder)
        if not found:
            raise AnchorDreamError(f"{folder} holds no trajectory files; run `anchordream expand` "
                                   "again or remove the folder to render the seed demos")
        return found, str(folder)
    return read_seeds(run), str(run.manifest.seed.path)


def settings(run, hashes: ContentHashes) -> str:
    """The key of everything besides the trajectory that decides a render's pixels."""
    m = run.manifest
    cameras = [[c.name, c.width, c.height, c.K.tolist(), c.pose.tolist(), c.attach_to] for c in run.cameras]
    return digest(m.render.model_dump(mode="json"), run.versions("renderer"), cameras, run.tile_mode,
                  embodiment_key(run, hashes), hashes.of(run.embodiment.mjcf_path))


def render_keys(run, trajectories: list[Trajectory], hashes: ContentHashes) -> dict[str, str]:
    """Per trajectory id, the key its render is made under: the trajectory and :func:`settings`."""
    common = settings(run, hashes)
    return {t.id: digest(trajectory_key(t), common) for t in trajectories}


def records(run) -> dict[str, dict[str, Any]]:
    """The index: per trajectory id, the key its render was made under and its report entry."""
    folder = run.out / RENDERS / INDEX
    found = {}
    for path in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            found[path.stem] = json.loads(path.read_text())
        except json.JSONDecodeError:
            continue  # a damaged record only costs rendering that trajectory again
    return found


def remove_others(out_dir: Path, ids: set[str]) -> None:
    """Remove the renders of trajectories that no longer exist."""
    for path in [*out_dir.glob("*.mp4"), *out_dir.glob("*.png"), *(out_dir / INDEX).glob("*.json"),
                 *(out_dir / MASKS).glob("*.safetensors")]:
        if path.stem not in ids and not path.name.startswith("."):
            path.unlink()


@dataclass
class RenderPlan:
    """What a render run does: every trajectory, the renders kept, the jobs for the others."""

    trajectories: list[Trajectory]
    source: str
    kept: dict[str, dict[str, Any]]
    jobs: list[RenderJob]

    def report(self, run, made: list[dict[str, Any]]) -> dict[str, Any]:
        """Write ``render_report.json`` once the jobs' entries ``made`` are all in; returns it."""
        manifest = run.manifest
        entries = {**self.kept, **{e["id"]: e for e in made}}
        ordered = [entries[t.id] for t in self.trajectories]
        report = {
            "renderer": manifest.render.renderer, "embodiment": run.embodiment.name,
            "source": self.source, "cameras": [c.name for c in run.cameras], "tile_mode": run.tile_mode,
            "rendered_now": len(self.jobs), "reused": len(self.kept),
            "trajectories": ordered, "warnings": [w for e in ordered for w in e["warnings"]],
        }
        atomic.write_json(run.out / RENDERS / REPORT, report)
        return report


def plan(run, executor, hashes: ContentHashes | None = None, force: bool = False) -> RenderPlan:
    """The renders of ``run`` to keep and the jobs for those whose key changed (every one
    with ``force``); removes the renders of trajectories that are gone."""
    manifest = run.manifest
    found, source = trajectories(run)
    out_dir = run.out / RENDERS
    out_dir.mkdir(parents=True, exist_ok=True)
    keys = render_keys(run, found, hashes or ContentHashes(run.out / HASHES))
    remove_others(out_dir, set(keys))
    made = {} if force else records(run)
    kept = {i: e for i, e in made.items() if e.get("key") == keys.get(i)
            and all(p.is_file() for p in (out_dir / f"{i}.mp4", out_dir / f"{i}.png", mask_path(out_dir, i)))}
    todo = [t for t in found if t.id not in kept]
    threads = worker_render_threads(executor, len(todo))
    jobs = [RenderJob(t, run.cameras, run.layout, out_dir, manifest.render.renderer, run.embodiment,
                      dict(manifest.render.params), render_threads=threads, key=keys[t.id]) for t in todo]
    return RenderPlan(found, source, kept, jobs)


def render(run, hashes: ContentHashes | None = None, force: bool = False) -> dict[str, Any]:
    """Render the trajectories of ``run`` whose key changed (every one with ``force``); writes
    the files and returns the report."""
    executor = run.executor()
    todo = plan(run, executor, hashes, force)
    return todo.report(run, executor.map(render_job, todo.jobs, description="rendering"))
