"""The generate stage: the backbone paints the scene around every robot-only render.

Each trajectory's render (``renders/<id>.mp4``, views tiled by the run's layout) is split
into its views and given to the backbone with the run's prompt, the trajectory and the
manifest's generation settings; the backbone is built once per worker, with the run's embodiment (its
FK gives the trajectory features), through the manifest's executor
(:func:`~anchordream.executors.map_with_state`: in this process for ``serial`` and, by
default, ``process``; one model per Ray actor for ``ray``; ``anchordream synthesize`` streams
the jobs instead, each starting as soon as its render is made: see pipeline.py). Outputs: ``generated/<id>.mp4``
(tiled like the render) and ``<id>.png`` (render | generated contact sheet), each written
atomically by the worker, and ``index.json``, written here after every video with the key it
was made under: the record of what is done, so an interrupted run resumes where it stopped,
and a job run twice (a retried task, a restarted worker) rewrites the same files.

A video's key is its render's key (the trajectory and the render settings), the backbone's
settings (section, plugin version, the contents of the model and adapter folders) and the
prompt: only videos whose key changed are generated again; those of trajectories that are
gone are removed.

With ``consistency.segmenter`` set, every video is scored (:mod:`anchordream.consistency`):
its index entry's ``consistency`` holds the worst window's robot IoU against the render's
mask (``score``), the mean and every window's, and the segmenter's key. The worker scores
the video it made; a video kept from before whose score was made by another segmenter (or
none) is scored here. ``consistency.png`` beside the index plots the scores' distribution.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import atomic
from ..consistency.score import Scorer, plot_scores
from ..consistency.segmenters import is_trained, segmenter_key
from ..errors import AnchorDreamError
from ..executors import map_with_state
from ..fingerprints import ContentHashes, digest
from ..generation import GenerationSettings
from ..plugins import get_manager
from ..robot_masks import mask_path, read_mask
from ..tiling import tile, untile
from ..trajectory import Trajectory
from ..video import contact_sheet, read_video, write_video
from .render import RENDERS, records, render_keys

GENERATED = "generated"
INDEX = "index.json"
#: the histogram of the videos' consistency scores, beside the index
SCORES_PLOT = "consistency.png"


def build_backbone(run) -> Any:
    return BackboneFactory.of(run)()


@dataclass
class BackboneFactory:
    """Builds the run's backbone in whichever worker calls it (picklable)."""

    name: str
    embodiment: Any
    params: dict[str, Any]

    @classmethod
    def of(cls, run) -> BackboneFactory:
        m = run.manifest
        return cls(m.backbone.name, run.embodiment, m.backbone_params())

    def __call__(self) -> Any:
        return get_manager().create("backbone", self.name, self.embodiment, **self.params)


@dataclass
class GenerateJob:
    """Everything a worker needs to generate one trajectory's video (picklable)."""

    trajectory: Trajectory
    render_path: Path
    out_dir: Path
    layout: Any
    settings: GenerationSettings
    prompt: str
    key: str
    #: scores the video against the render's mask (None: no segmenter configured)
    scorer: Scorer | None = None
    #: the video is kept: only its score is to be made (once its render, being made again, is)
    score_only: bool = False


def generate_job(backbone, job: GenerateJob) -> dict[str, Any]:
    """Generate one video and its contact sheet (each written atomically); returns its index
    entry (with the video's consistency score when the job has a scorer). A ``score_only``
    job scores the video already there."""
    traj, layout = job.trajectory, job.layout
    if job.score_only:
        video, _ = read_video(job.out_dir / f"{traj.id}.mp4")
        return {"id": traj.id, "key": job.key, "frames": len(video), "prompt": job.prompt,
                "consistency": score_video(job.scorer, video, job.render_path.parent, traj.id, layout)}
    render, _ = read_video(job.render_path)
    if render.shape[1:3] != layout.frame_shape:
        raise AnchorDreamError(
            f"{job.render_path} is {render.shape[2]}x{render.shape[1]} but the cameras tile to "
            f"{layout.frame_shape[1]}x{layout.frame_shape[0]}; re-run the render stage")
    result = backbone.generate(untile(render, layout), job.prompt, traj, job.settings)
    video = tile(result.views, layout)
    write_video(job.out_dir / f"{traj.id}.mp4", video, traj.fps)
    contact_sheet(np.concatenate([render, video], axis=2), job.out_dir / f"{traj.id}.png",
                  columns=3, max_frames=6, title=f"{traj.id}: render | generated")
    entry = {"id": traj.id, "key": job.key, "frames": len(video), "prompt": job.prompt}
    if job.scorer is not None:
        entry["consistency"] = score_video(job.scorer, video, job.render_path.parent, traj.id, layout)
    return entry


def score_video(scorer: Scorer, video: np.ndarray, renders: Path, trajectory_id: str, layout) -> dict[str, Any]:
    """The consistency score of a tiled generated video against its render's robot mask."""
    mask = read_mask(mask_path(renders, trajectory_id))
    return scorer.score(untile(video, layout), [v[..., 0] for v in untile(mask[..., None], layout)])


def scorer(run, hashes: ContentHashes) -> Scorer | None:
    """What scores the run's videos: the segmenter trained in ``consistency.segmenter`` (None
    when not set), under its key, in the run's generation windows."""
    c = run.manifest.consistency
    if c.segmenter is None:
        return None
    if not is_trained(c.segmenter):
        raise AnchorDreamError(f"consistency.segmenter: {c.segmenter} holds no trained robot segmenter; train it "
                               "with `anchordream consistency train MANIFEST` (or remove consistency.segmenter)")
    g = run.manifest.backbone.generation
    return Scorer(c.name, dict(c.params), c.segmenter, segmenter_key(run, hashes), g.window, g.condition_frames)


def score_recorded(run, index: dict[str, Any], scoring: Scorer | None, ids: Collection[str]) -> int:
    """Bring the scores of the recorded videos ``ids`` in line with ``scoring``: each made by
    another segmenter (or none) is made now from its video; with no scorer, scores are
    dropped. Returns how many were scored."""
    out_dir = run.out / GENERATED
    count = 0
    for i in ids:
        entry = index.get(i)
        if entry is None:
            continue
        if scoring is None:
            entry.pop("consistency", None)
        elif entry.get("consistency", {}).get("segmenter") != scoring.key:
            video, _ = read_video(out_dir / f"{i}.mp4")
            entry["consistency"] = score_video(scoring, video, run.out / RENDERS, i, run.layout)
            count += 1
    return count


def plot_index_scores(run, index: dict[str, Any]) -> Path | None:
    """``consistency.png``: the scores' histogram (with ``consistency.min_score``), if any are scored."""
    scores = {i: e["consistency"]["score"] for i, e in index.items() if "consistency" in e}
    path = run.out / GENERATED / SCORES_PLOT
    if not scores:
        path.unlink(missing_ok=True)
        return None
    return plot_scores(scores, path, run.manifest.consistency.min_score, title=run.manifest.name)


def generation_settings(run) -> GenerationSettings:
    return GenerationSettings.from_config(run.manifest.backbone.generation)


def settings(run, hashes: ContentHashes) -> str:
    """The key of what, besides the render and the prompt, decides a generated video."""
    b = run.manifest.backbone
    return digest(b.model_dump(mode="json", exclude={"model", "lora"}), run.versions("backbone"),
                  hashes.of(b.model) if b.model is not None else None, [hashes.of(p) for p in b.lora])


def video_keys(run, trajectories: list[Trajectory], hashes: ContentHashes,
               rendering: Collection[str] = ()) -> dict[str, str]:
    """Per trajectory id, the key of its video: its render's key, :func:`settings`, its prompt.
    Every render must be there and made under its key, but those ``rendering`` (being made now)."""
    renders = render_keys(run, trajectories, hashes)
    made = records(run)
    stale = [i for i, key in renders.items() if i not in rendering and made.get(i, {}).get("key") != key]
    if stale:
        raise AnchorDreamError(f"the render of {', '.join(stale[:3])} in {run.out / RENDERS} is missing or was made "
                               "from another trajectory or render settings; run the render stage first")
    common = settings(run, hashes)
    return {t.id: digest(renders[t.id], common, run.prompt(t)) for t in trajectories}


def read_index(run) -> dict[str, Any]:
    """The generate stage's record: per trajectory id, its video's key, prompt and score ({} if none)."""
    path = run.out / GENERATED / INDEX
    return json.loads(path.read_text()) if path.is_file() else {}


def remove_others(out_dir: Path, index: dict[str, Any], ids: set[str]) -> None:
    """Remove the videos of trajectories that no longer exist."""
    for path in [*out_dir.glob("*.mp4"), *out_dir.glob("*.png")]:
        if path.stem not in ids and not path.name.startswith(".") and path.name != SCORES_PLOT:
            path.unlink()
    for gone in set(index) - ids:
        del index[gone]


@dataclass
class GeneratePlan:
    """What a generate run does: the index (the record of what is done) and the jobs to do."""

    index_path: Path
    index: dict[str, Any]
    jobs: list[GenerateJob]
    videos: int
    run: Any = None

    def record(self, entry: dict[str, Any]) -> None:
        """Record a finished job's video in the index, at once: an interrupted run resumes here."""
        entry = dict(entry)
        self.index[entry.pop("id")] = entry
        atomic.write_json(self.index_path, self.index)

    def finish(self) -> dict[str, Any]:
        """Once every job is recorded: clear what killed workers left; returns the stage's result."""
        if self.jobs:
            atomic.remove_stale_temporaries(self.index_path.parent)  # the run holds the output's lock
        made = sum(not job.score_only for job in self.jobs)
        result = {"videos": self.videos, "generated_now": made, "reused": self.videos - made}
        if self.run is not None and plot_index_scores(self.run, self.index) is not None:
            scores = [e["consistency"]["score"] for e in self.index.values() if "consistency" in e]
            result["consistency"] = {"scored": len(scores), "min": min(scores), "median": float(np.median(scores)),
                                     "plot": str(self.index_path.parent / SCORES_PLOT)}
        return result


def plan(run, trajectories: list[Trajectory], hashes: ContentHashes, force: bool = False,
         rendering: Collection[str] = ()) -> GeneratePlan:
    """The jobs for the videos of ``trajectories`` whose key changed (every one with
    ``force``); ``rendering``: the ids whose render is being made now (their jobs wait for
    it). Removes the videos of trajectories that are gone."""
    out_dir = run.out / GENERATED
    out_dir.mkdir(parents=True, exist_ok=True)
    index_path = out_dir / INDEX
    index = json.loads(index_path.read_text()) if index_path.is_file() and not force else {}
    keys = video_keys(run, trajectories, hashes, rendering)
    remove_others(out_dir, index, set(keys))
    todo = [t for t in trajectories
            if index.get(t.id, {}).get("key") != keys[t.id] or not (out_dir / f"{t.id}.mp4").is_file()]
    scoring = scorer(run, hashes)
    making = {t.id for t in todo}
    kept = set(keys) - making
    # a kept video whose render is being made again (a run from before renders kept their
    # masks) is scored once that render is: a job of its own
    rescore = {i for i in kept if i in rendering and scoring is not None
               and index[i].get("consistency", {}).get("segmenter") != scoring.key}
    score_recorded(run, index, scoring, kept - rescore)
    atomic.write_json(index_path, index)
    base = generation_settings(run)
    to_do = making | rescore
    jobs = [GenerateJob(t, run.out / RENDERS / f"{t.id}.mp4", out_dir, run.layout,
                        dataclasses.replace(base, fps=t.fps), run.prompt(t), keys[t.id], scoring,
                        score_only=t.id in rescore)
            for t in trajectories if t.id in to_do]
    return GeneratePlan(index_path, index, jobs, len(trajectories), run)


def rescore(run, hashes: ContentHashes) -> dict[str, Any]:
    """Score every recorded video whose score is not the current segmenter's (``anchordream
    consistency score``); writes the index and the histogram. Returns the scores by id."""
    index_path = run.out / GENERATED / INDEX
    if not index_path.is_file():
        raise AnchorDreamError(f"{index_path} does not exist: no videos were generated in {run.out}; run "
                               "`anchordream synthesize MANIFEST` first")
    scoring = scorer(run, hashes)
    if scoring is None:
        raise AnchorDreamError("consistency.segmenter is not set; set it to the folder `anchordream consistency "
                               "train MANIFEST` wrote")
    index = json.loads(index_path.read_text())
    made = [i for i in index if (run.out / GENERATED / f"{i}.mp4").is_file()]
    scored_now = score_recorded(run, index, scoring, made)
    atomic.write_json(index_path, index)
    plot = plot_index_scores(run, index)
    return {"scores": {i: index[i]["consistency"] for i in made}, "scored_now": scored_now, "plot": plot}


def generate(run, trajectories: list[Trajectory], hashes: ContentHashes, force: bool = False) -> dict[str, Any]:
    """Generate the videos of ``trajectories`` whose key changed (every one with ``force``)."""
    todo = plan(run, trajectories, hashes, force)
    if todo.jobs:
        map_with_state(run.executor(), BackboneFactory.of(run), generate_job, todo.jobs,
                       description="generating", on_result=lambda i, entry: todo.record(entry))
    return todo.finish()
