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
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
import time
from functools import cached_property
from pathlib import Path
from typing import Any

from . import atomic
from .config import Manifest, check_run, validate_manifest
from .errors import AnchorDreamError
from .fingerprints import HASHES, ContentHashes, digest, embodiment_key
from .lock import OutputLock
from .plugins import get_manager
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
    "generate": {"dataset_reader", "embodiment", "backbone", "executor"},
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
            "generate": lambda: (generate_stage.settings(run, hashes), m.task),
            "write": lambda: (dump(m.output), run.versions("dataset_writer")),
        }
        found: dict[str, str] = {}
        previous = None
        for stage in STAGES[:STAGES.index(until) + 1]:
            previous = found[stage] = digest(previous, *inputs[stage]())
        return found

    def is_done(self, stage: str) -> bool:
        entry = self.record.get("stages", {}).get(stage, {})
        return entry.get("fingerprint") == self.fingerprints(stage)[stage] and entry.get("status") == "done"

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
        if not force and self.is_done("expand") and (self.out / "trajectories").is_dir():
            return None
        started = time.perf_counter()
        report = expand_stage.expand(self.run_context)
        self._mark("expand", time.perf_counter() - started, accepted=report["accepted"],
                   generated=report["generated"], rejected=report["rejected"])
        return report

    def render(self, force: bool = False) -> dict[str, Any] | None:
        if not force and self.is_done("render") and (self.out / "renders").is_dir():
            return None
        started = time.perf_counter()
        report = render_stage.render(self.run_context, self.hashes, force=force)
        self._mark("render", time.perf_counter() - started, videos=len(report["trajectories"]),
                   rendered_now=report["rendered_now"], reused=report["reused"], warnings=report["warnings"])
        return report

    def generate(self, force: bool = False) -> dict[str, Any] | None:
        if not force and self.is_done("generate"):
            return None
        started = time.perf_counter()
        result = generate_stage.generate(self.run_context, self.trajectories(), self.hashes, force=force)
        self._mark("generate", time.perf_counter() - started, **result)
        return result

    def write(self, force: bool = False) -> Path | None:
        target = self.out / write_stage.DATASET
        if not force and self.is_done("write") and target.is_dir():
            return None
        started = time.perf_counter()
        trajectories = self.trajectories()
        ours = self.record.get("stages", {}).get("write", {}).get("dataset") == str(target)
        path = write_stage.write(self.run_context, trajectories, self.provenance(), replace_ours=ours)
        self._mark("write", time.perf_counter() - started, dataset=str(target), episodes=len(trajectories))
        return path

    def run(self, stages: tuple[str, ...] = STAGES, force: bool = False) -> dict[str, Any]:
        """Run ``stages`` in order; returns what each stage did (``"skipped"`` if up to date)."""
        unknown = [s for s in stages if s not in STAGES]
        if unknown:
            raise AnchorDreamError(f"unknown stage(s) {unknown}; stages: {', '.join(STAGES)}")
        with OutputLock(self.out):
            atomic.remove_stale_temporaries(self.out)   # a killed run's; no other run can be writing
            self.record = self._read_record()            # a run that held the lock before may have changed it
            done: dict[str, Any] = {}
            for stage in STAGES:
                if stage in stages:
                    result = getattr(self, stage)(force=force)
                    done[stage] = "skipped (up to date)" if result is None else result
        return done
