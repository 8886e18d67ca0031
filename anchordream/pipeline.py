"""Algorithm 1 end to end: seed demos -> expanded trajectories -> robot-only renders ->
generated videos -> a synthetic dataset, resumable and with provenance.

The stages themselves are library functions of a run context (``anchordream/stages/``);
the pipeline runs them in order and keeps the record. Each stage writes under the
manifest's ``output.path``::

    trajectories/            expanded trajectories (expand stage, + expand/report.json)
    renders/<id>.mp4         robot-only renders, cameras tiled (render stage), + index/<id>.json
    generated/<id>.mp4       the backbone's videos, cameras tiled, + <id>.png render|video sheet, index.json
    dataset/                 the synthetic dataset (write stage)
    pipeline.json            per stage: fingerprint, seconds, outputs; and the provenance
    .input-hashes.json       the content hashes of the files the stages read, by size and mtime

A stage whose fingerprint (its manifest sections, the versions of the plugins it uses, the
contents of the files it reads: seed dataset, robot, model and adapter folders; and the
fingerprints of the stages before it) matches what ``pipeline.json`` recorded is skipped.
File contents are hashed once and then known by size and mtime
(:class:`~anchordream.fingerprints.ContentHashes`, ``.input-hashes.json``). A stage that
runs redoes only the items whose own key changed: render and generate work per trajectory
and keep the renders and videos whose trajectory and settings are the same, so a run that
was interrupted goes on where it stopped, and a trajectory that expansion gives again
unchanged keeps its render and video.

``anchordream synthesize`` (:meth:`Pipeline.run` with more than one of render, generate and
write to do) streams them instead of running one after the other: every trajectory's render
job is submitted at once, the generate stage's workers start (build their models) while the
renders run, a trajectory's generate job starts as soon as its render is made, and the
dataset writer is handed each episode, in the trajectories' order, as soon as its video is
recorded (:func:`synthesize`). A stage is recorded as done when its last item is (its
``seconds`` then count from the stream's start, so the stages' times overlap); what each item
left is the same as stage by stage, so a stopped stream resumes like a stopped stage. One
progress bar counts the run's renders, videos and episodes.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
import time
from contextlib import ExitStack
from functools import cached_property
from pathlib import Path
from typing import Any

from . import atomic
from .config import Manifest, check_run, validate_manifest
from .errors import AnchorDreamError
from .executors import sigterm_unwinds, stream, stream_with_state
from .fingerprints import HASHES, ContentHashes, digest, embodiment_key
from .lock import OutputLock
from .plugins import get_manager
from .progress import progress_bar
from .stages import expand as expand_stage
from .stages import generate as generate_stage
from .stages import render as render_stage
from .stages import write as write_stage
from .stages.context import RunContext
from .version import __version__

STAGES = ("expand", "render", "generate", "write")
RECORD = "pipeline.json"
#: the plugin kinds each job uses: what is validated before it runs
STAGE_KINDS = {
    "expand": {"dataset_reader", "embodiment", "operator", "executor"},
    "render": {"dataset_reader", "embodiment", "renderer", "executor"},
    "generate": {"dataset_reader", "embodiment", "backbone", "executor", "segmenter"},
    "write": {"dataset_reader", "embodiment", "dataset_writer"},
    "train": {"dataset_reader", "embodiment", "renderer", "backbone", "trainer"},
}


class Pipeline:
    """The whole synthesis job of one manifest."""

    def __init__(self, manifest: Manifest):
        self.manifest = manifest
        self.run_context = RunContext.from_manifest(manifest)
        self.out = manifest.output.path
        self.record_path = self.out / RECORD
        self.record = self._read_record()

    def _read_record(self) -> dict[str, Any]:
        if not self.record_path.is_file():
            return {}
        try:
            return json.loads(self.record_path.read_text())
        except json.JSONDecodeError:
            return {}  # a damaged record only costs a re-run

    @classmethod
    def from_manifest(cls, path: str | Path, stages: tuple[str, ...] = STAGES) -> Pipeline:
        """Load and validate a manifest: schema, files, and the plugins ``stages`` use (every
        mistake found, one line each)."""
        unknown = [s for s in stages if s not in STAGE_KINDS]
        if unknown:
            raise AnchorDreamError(f"unknown stage(s) {unknown}; stages: {', '.join(STAGE_KINDS)}")
        pipeline = cls(validate_manifest(path, kinds=set().union(*(STAGE_KINDS[s] for s in stages))))
        if "generate" in stages:   # what the backbone can tell from its configuration, before any work
            check_run(pipeline.manifest, lambda: pipeline.run_context.layout.frame_shape)
        return pipeline

    @property
    def robot(self):
        return self.run_context.embodiment

    # -- bookkeeping ---------------------------------------------------------------------
    @cached_property
    def hashes(self) -> ContentHashes:
        """The contents of the files the stages read, as this run first saw them."""
        return ContentHashes(self.out / HASHES)

    def fingerprints(self, until: str = STAGES[-1]) -> dict[str, str]:
        """The fingerprints of the stages up to ``until`` (only what those read is hashed)."""
        m, run, hashes = self.manifest, self.run_context, self.hashes
        dump = lambda model: model.model_dump(mode="json")
        inputs = {
            "expand": lambda: (dump(m.seed), hashes.of(m.seed.path), embodiment_key(run, hashes), dump(m.expand),
                               run.versions("dataset_reader", "operator")),
            "render": lambda: (render_stage.settings(run, hashes),),
            # the scores' settings only when set: a run without them keeps its fingerprints
            "generate": lambda: (generate_stage.settings(run, hashes), m.task,
                                 *([generate_stage.scorer(run, hashes).key] if m.consistency.segmenter else [])),
            "write": lambda: (dump(m.output), run.versions("dataset_writer"),
                              *([m.consistency.min_score] if m.consistency.min_score is not None else [])),
        }
        found: dict[str, str] = {}
        previous = None
        for stage in STAGES[:STAGES.index(until) + 1]:
            previous = found[stage] = digest(previous, *inputs[stage]())
        return found

    def is_done(self, stage: str) -> bool:
        entry = self.record.get("stages", {}).get(stage, {})
        return entry.get("fingerprint") == self.fingerprints(stage)[stage] and entry.get("status") == "done"

    def up_to_date(self, stage: str) -> bool:
        """Recorded as done under its current fingerprint, and its output still there."""
        output = {"expand": self.out / "trajectories", "render": self.out / render_stage.RENDERS,
                  "write": self.out / write_stage.DATASET}.get(stage)
        return self.is_done(stage) and (output is None or output.is_dir())

    def _mark(self, stage: str, seconds: float, **info: Any) -> None:
        self.record.setdefault("stages", {})[stage] = {
            "status": "done", "fingerprint": self.fingerprints(stage)[stage],
            "seconds": round(seconds, 3), "finished": time.strftime("%Y-%m-%dT%H:%M:%S"), **info}
        self.record["provenance"] = self.provenance()
        atomic.write_json(self.record_path, self.record)

    def provenance(self) -> dict[str, Any]:
        m = self.manifest
        manager = get_manager()
        components = []
        for kind, name, _, params in m.plugin_refs():
            comp = manager.get(kind, name)
            components.append({"kind": kind, "name": name, "distribution": comp.plugin.distribution,
                               "version": comp.plugin.version, "params": params})
        source = m.source
        return {
            "anchordream": __version__, "python": sys.version.split()[0],
            "platform": platform.platform(), "manifest": str(source) if source else None,
            "manifest_sha256": hashlib.sha256(source.read_bytes()).hexdigest() if source else None,
            "manifest_data": m.model_dump(mode="json"), "components": components,
            "embodiment": {"name": self.robot.name, "descriptor": str(self.robot.source),
                           "urdf": str(self.robot.urdf_path)},
            "random_seeds": {"expand": m.expand.seed, "generate": m.backbone.generation.seed},
        }

    def trajectories(self):
        """What the render, generate and write stages work on: expanded trajectories, else the seeds."""
        return render_stage.trajectories(self.run_context)[0]

    # -- stages --------------------------------------------------------------------------
    def expand(self, force: bool = False) -> dict[str, Any] | None:
        if not force and self.up_to_date("expand"):
            return None
        started = time.perf_counter()
        report = expand_stage.expand(self.run_context)
        self._mark("expand", time.perf_counter() - started, accepted=report["accepted"],
                   generated=report["generated"], rejected=report["rejected"])
        return report

    def render(self, force: bool = False) -> dict[str, Any] | None:
        if not force and self.up_to_date("render"):
            return None
        started = time.perf_counter()
        report = render_stage.render(self.run_context, self.hashes, force=force)
        self._mark_render(report, started)
        return report

    def _mark_render(self, report: dict[str, Any], started: float) -> None:
        self._mark("render", time.perf_counter() - started, videos=len(report["trajectories"]),
                   rendered_now=report["rendered_now"], reused=report["reused"], warnings=report["warnings"])

    def generate(self, force: bool = False) -> dict[str, Any] | None:
        if not force and self.up_to_date("generate"):
            return None
        started = time.perf_counter()
        result = generate_stage.generate(self.run_context, self.trajectories(), self.hashes, force=force)
        self._mark("generate", time.perf_counter() - started, **result)
        return result

    def write(self, force: bool = False) -> Path | None:
        if not force and self.up_to_date("write"):
            return None
        started = time.perf_counter()
        trajectories = self.trajectories()
        path, written = self._write(trajectories)
        self._mark("write", time.perf_counter() - started, dataset=str(path), **written)
        return path

    def _write(self, trajectories, wait_for=None, index=None) -> tuple[Path, dict[str, Any]]:
        """Write the dataset; ``index``: the generate stage's (live while it streams; else read
        here). Returns its path and what the record keeps: episodes, and those left out."""
        target = self.out / write_stage.DATASET
        ours = self.record.get("stages", {}).get("write", {}).get("dataset") == str(target)
        index = generate_stage.read_index(self.run_context) if index is None else index
        selection = write_stage.selection(self.run_context, index)
        path = write_stage.write(self.run_context, trajectories, self.provenance(), replace_ours=ours,
                                 wait_for=wait_for, index=index, selection=selection)
        written = {"episodes": len(trajectories) - len(selection.dropped if selection else [])}
        if selection is not None:
            written["dropped"] = selection.dropped
        return path, written

    def run(self, stages: tuple[str, ...] = STAGES, force: bool = False) -> dict[str, Any]:
        """Run ``stages`` in order, render, generate and write streamed into one another when
        more than one of them is to do (:meth:`synthesize`); returns what each stage did
        (``"skipped (up to date)"`` if it was)."""
        unknown = [s for s in stages if s not in STAGES]
        if unknown:
            raise AnchorDreamError(f"unknown stage(s) {unknown}; stages: {', '.join(STAGES)}")
        with OutputLock(self.out), sigterm_unwinds(), ExitStack() as stack:
            atomic.remove_stale_temporaries(self.out)   # a killed run's; no other run can be writing
            self.record = self._read_record()            # a run that held the lock before may have changed it
            done: dict[str, Any] = {}
            # what is due does not hang on the expansion (fingerprints are of inputs, not outputs)
            due = [s for s in STAGES[1:] if s in stages and (force or not self.up_to_date(s))]
            executor = factory = None
            if "generate" in due and len(due) > 1:
                executor, factory = self.run_context.executor(), generate_stage.BackboneFactory.of(self.run_context)
                if hasattr(executor, "prepare"):   # its model workers start during the expansion
                    stack.callback(executor.prepare(factory))
            if "expand" in stages:
                done["expand"] = self.expand(force=force)
            if executor is not None:
                done.update(self.synthesize(tuple(due), force=force, executor=executor, factory=factory))
            for stage in STAGES[1:]:
                if stage in stages and stage not in done:
                    done[stage] = getattr(self, stage)(force=force) if stage in due else None
            return {s: "skipped (up to date)" if done[s] is None else done[s] for s in STAGES if s in done}

    def synthesize(self, stages: tuple[str, ...] = STAGES[1:], force: bool = False, executor: Any = None,
                   factory: Any = None) -> dict[str, Any]:
        """Render, generate and write (``stages``: generate and the others of them to do) as one
        stream of per-trajectory work; returns what each did, as :meth:`render`, :meth:`generate`
        and :meth:`write` do. The dataset is the one the stages give one after the other: the
        episodes reach the writer in the trajectories' order, whatever order their videos
        finish in, and it is swapped in whole at the end. Call it inside :meth:`run` (which
        holds the output's lock); ``executor``, ``factory``: the run's executor and backbone
        factory, if made already (``executor.prepare(factory)``)."""
        run, hashes = self.run_context, self.hashes
        started = time.perf_counter()
        executor = executor or run.executor()
        if "render" in stages:
            renders = render_stage.plan(run, executor, hashes, force=force)
            trajectories = renders.trajectories
        else:
            renders, trajectories = None, self.trajectories()
        rendering = {job.trajectory.id for job in renders.jobs} if renders else set()
        videos = generate_stage.plan(run, trajectories, hashes, force=force, rendering=rendering)
        waiting = {job.trajectory.id: job for job in videos.jobs}   # a job waits for its render
        unrecorded = set(waiting)
        writing = "write" in stages
        done: dict[str, Any] = {}
        total = len(rendering) + len(waiting) + (len(trajectories) if writing else 0)

        with ExitStack() as stack, progress_bar("synthesizing", total) as advance:
            def opened(jobs):
                if hasattr(jobs, "close"):
                    stack.callback(jobs.close)   # an error anywhere stops every worker
                return jobs

            made = opened(stream(executor, render_stage.render_job, renders.jobs, "rendering")) \
                if rendering else iter(())

            def generate_jobs():
                yield from (job for job in videos.jobs if job.trajectory.id not in rendering)
                entries = []
                for _, entry in made:
                    entries.append(entry)
                    advance()
                    if entry["id"] in waiting:
                        yield waiting[entry["id"]]
                if renders is not None:
                    done["render"] = report = renders.report(run, entries)
                    self._mark_render(report, started)

            jobs = generate_jobs()
            generated = opened(stream_with_state(executor, factory or generate_stage.BackboneFactory.of(run),
                                                 generate_stage.generate_job, jobs, "generating",
                                                 total=len(waiting))) if waiting else None

            def next_video() -> None:
                _, entry = next(generated, (None, None))
                if entry is None:
                    raise AnchorDreamError(f"the executor ended the generate stage without the videos of "
                                           f"{', '.join(sorted(unrecorded)[:3])}; run again to make them")
                unrecorded.discard(entry["id"])
                videos.record(entry)
                advance()
                if not unrecorded:
                    for _ in generated:   # nothing is left but to end it: its workers stop
                        raise AnchorDreamError("the generate stage gave more videos than it had jobs")
                    done["generate"] = result = videos.finish()
                    self._mark("generate", time.perf_counter() - started, **result)

            def wait_for(traj) -> None:
                while traj.id in unrecorded:
                    next_video()
                advance()

            if generated is None:
                for _ in jobs:   # renders whose videos are kept: there is nothing to wait for
                    pass
                if "generate" in stages:
                    done["generate"] = result = videos.finish()
                    self._mark("generate", time.perf_counter() - started, **result)
            if writing:
                done["write"], written = self._write(trajectories, wait_for, videos.index)
                self._mark("write", time.perf_counter() - started, dataset=str(done["write"]), **written)
            while unrecorded:
                next_video()
        return done
