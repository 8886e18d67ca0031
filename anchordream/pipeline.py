"""Algorithm 1 end to end: seed demos -> expanded trajectories -> robot-only renders ->
generated videos -> a LeRobot dataset, resumable and with provenance.

Each stage writes under the manifest's ``output.path``::

    trajectories/            expanded trajectories (expand stage, + expand/report.json)
    renders/<id>.mp4         robot-only renders, cameras tiled (render stage)
    generated/<id>.mp4       the backbone's videos, cameras tiled, + <id>.png render|video sheet
    dataset/                 the synthetic dataset (write stage)
    pipeline.json            per stage: fingerprint, seconds, outputs; and the provenance

A stage whose fingerprint (its manifest sections and the fingerprints of the stages before
it) matches what ``pipeline.json`` recorded is skipped. The generate stage also resumes
per trajectory: videos already made with the same fingerprint are kept, so an interrupted
run goes on where it stopped.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import AnchorDreamError
from .manifest import Manifest, check_plugins, load_manifest
from .progress import progress_bar

STAGES = ("expand", "render", "generate", "write")
RECORD = "pipeline.json"


def _fingerprint(*parts: Any) -> str:
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str))
    tmp.replace(path)


class Pipeline:
    """The whole synthesis job of one manifest."""

    def __init__(self, manifest: Manifest):
        self.manifest = manifest
        self.out = manifest.output.path
        self.record_path = self.out / RECORD
        self.record: dict[str, Any] = {}
        if self.record_path.is_file():
            try:
                self.record = json.loads(self.record_path.read_text())
            except json.JSONDecodeError:
                self.record = {}  # a damaged record only costs a re-run
        self._robot = None

    @classmethod
    def from_manifest(cls, path: str | Path) -> Pipeline:
        """Load and fully validate a manifest (schema, files, plugins)."""
        manifest = load_manifest(path)
        check_plugins(manifest)
        return cls(manifest)

    # -- bookkeeping ---------------------------------------------------------------------
    @property
    def robot(self):
        if self._robot is None:
            import anchordream

            m = self.manifest
            self._robot = anchordream.embodiment(m.embodiment.name, **m.embodiment.params)
        return self._robot

    def fingerprints(self) -> dict[str, str]:
        m = self.manifest
        dump = lambda model: model.model_dump(mode="json") if model is not None else None  # noqa: E731
        cameras = [c if isinstance(c, str) else c.model_dump(mode="json") for c in m.cameras or []]
        expand = _fingerprint(dump(m.seed), dump(m.embodiment), dump(m.expand))
        render = _fingerprint(expand, dump(m.render), cameras)
        generate = _fingerprint(render, dump(m.backbone), m.task)
        write = _fingerprint(generate, dump(m.output))
        return {"expand": expand, "render": render, "generate": generate, "write": write}

    def is_done(self, stage: str) -> bool:
        entry = self.record.get("stages", {}).get(stage, {})
        return entry.get("fingerprint") == self.fingerprints()[stage] and entry.get("status") == "done"

    def _mark(self, stage: str, seconds: float, **info: Any) -> None:
        self.record.setdefault("stages", {})[stage] = {
            "status": "done", "fingerprint": self.fingerprints()[stage],
            "seconds": round(seconds, 3), "finished": time.strftime("%Y-%m-%dT%H:%M:%S"), **info}
        self.record["provenance"] = self.provenance()
        self.out.mkdir(parents=True, exist_ok=True)
        _write_json(self.record_path, self.record)

    def provenance(self) -> dict[str, Any]:
        from .plugins import get_manager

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
            "random_seeds": {"expand": m.expand.seed, "generate": m.backbone.generation.seed},
        }

    # -- stages --------------------------------------------------------------------------
    def expand(self, force: bool = False) -> dict[str, Any] | None:
        if not force and self.is_done("expand") and (self.out / "trajectories").is_dir():
            return None
        from .expand.runner import expand_manifest

        started = time.perf_counter()
        report = expand_manifest(self.manifest)
        self._mark("expand", time.perf_counter() - started, accepted=report["accepted"],
                   generated=report["generated"], rejected=report["rejected"])
        return report

    def render(self, force: bool = False) -> dict[str, Any] | None:
        if not force and self.is_done("render") and (self.out / "renders").is_dir():
            return None
        from .commands.render import render_manifest

        started = time.perf_counter()
        report = render_manifest(self.manifest)
        self._mark("render", time.perf_counter() - started, videos=len(report["trajectories"]),
                   warnings=report["warnings"])
        return report

    def cameras(self):
        from .camera import resolve_cameras

        return resolve_cameras(self.manifest.cameras, self.robot.default_cameras)

    def trajectories(self):
        from .commands.render import trajectories_for

        return trajectories_for(self.manifest)[0]

    def _layout(self):
        from .tiling import TileLayout

        cams = self.cameras()
        sizes = {(c.height, c.width) for c in cams}
        if len(sizes) != 1:
            raise AnchorDreamError(f"cameras have different sizes {sorted(sizes)}; the video model needs "
                                   "one size for every camera: set width and height alike")
        (h, w), = sizes
        return cams, TileLayout.for_views(len(cams), h, w)

    def build_backbone(self):
        import anchordream

        m = self.manifest
        return anchordream.backbone(m.backbone.name, **m.backbone_params())

    def generate(self, force: bool = False) -> dict[str, Any] | None:
        if not force and self.is_done("generate"):
            return None
        from .backbone import GenerationSettings
        from .tiling import tile, untile
        from .video import contact_sheet, read_video, write_video

        started = time.perf_counter()
        m = self.manifest
        fingerprint = self.fingerprints()["generate"]
        cams, layout = self._layout()
        trajectories = self.trajectories()
        out_dir = self.out / "generated"
        out_dir.mkdir(parents=True, exist_ok=True)
        index_path = out_dir / "index.json"
        index = json.loads(index_path.read_text()) if index_path.is_file() and not force else {}
        todo = [t for t in trajectories
                if index.get(t.id, {}).get("fingerprint") != fingerprint or not (out_dir / f"{t.id}.mp4").is_file()]
        backbone = self.build_backbone() if todo else None
        base_settings = GenerationSettings.from_config(m.backbone.generation)
        with progress_bar("generating", total=len(todo)) as advance:
            for traj in todo:
                render_path = self.out / "renders" / f"{traj.id}.mp4"
                render, _ = read_video(render_path)
                if render.shape[1:3] != layout.frame_shape:
                    raise AnchorDreamError(
                        f"{render_path} is {render.shape[2]}x{render.shape[1]} but the cameras tile to "
                        f"{layout.frame_shape[1]}x{layout.frame_shape[0]}; re-run the render stage")
                settings = dataclasses.replace(base_settings, fps=traj.fps)
                prompt = m.backbone.generation.prompt or traj.task or m.task or ""
                if not prompt:
                    raise AnchorDreamError("no prompt: set task: in the manifest (or "
                                           "backbone.generation.prompt), or use a dataset with task text")
                result = backbone.generate(untile(render, layout), prompt, traj, settings)
                video = tile(result.views, layout) if len(result.views) > 1 else result.views[0]
                write_video(out_dir / f"{traj.id}.mp4", video, traj.fps)
                contact_sheet(np.concatenate([render, video], axis=2), out_dir / f"{traj.id}.png",
                              columns=3, max_frames=6, title=f"{traj.id}: render | generated")
                index[traj.id] = {"fingerprint": fingerprint, "frames": len(video), "prompt": prompt}
                _write_json(index_path, index)  # after each video: an interrupted run resumes here
                advance()
        self._mark("generate", time.perf_counter() - started, videos=len(trajectories),
                   generated_now=len(todo), reused=len(trajectories) - len(todo))
        return {"videos": len(trajectories), "generated_now": len(todo)}

    def write(self, force: bool = False) -> Path | None:
        target = self.out / "dataset"
        if not force and self.is_done("write") and target.is_dir():
            return None
        import anchordream

        from .tiling import untile
        from .video import read_video

        started = time.perf_counter()
        m = self.manifest
        cams, layout = self._layout()
        trajectories = self.trajectories()
        fps = {t.fps for t in trajectories}
        if len(fps) != 1:
            raise AnchorDreamError(f"trajectories have different fps {sorted(fps)}; a dataset has one fps")
        names = [*self.robot.joint_names, "gripper"]

        def episodes():
            for traj in trajectories:
                frames, _ = read_video(self.out / "generated" / f"{traj.id}.mp4")
                state = np.concatenate([traj.joints, traj.gripper[:, None]], axis=1)
                # absolute joint targets: the next state, the last one held
                action = np.concatenate([state[1:], state[-1:]], axis=0)
                yield {"videos": {c.name: v for c, v in zip(cams, untile(frames, layout))},
                       "state": state, "action": action, "task": traj.task or m.task or "",
                       "state_names": names, "action_names": names}

        writer = anchordream.dataset_writer(m.output.writer, **m.output.params)
        # a dataset this pipeline wrote before is replaced; it is kept aside until the new one is complete
        ours = self.record.get("stages", {}).get("write", {}).get("dataset") == str(target)
        aside = target.with_name(f".{target.name}.previous")
        if target.exists():
            if not ours:
                raise AnchorDreamError(f"{target} exists and was not written by this pipeline; move it away")
            shutil.rmtree(aside, ignore_errors=True)
            target.rename(aside)
        try:
            path = writer.write(target, episodes(), fps.pop())
        except BaseException:
            if aside.exists() and not target.exists():
                aside.rename(target)
            raise
        shutil.rmtree(aside, ignore_errors=True)
        meta = Path(path) / "meta"
        meta.mkdir(exist_ok=True)
        _write_json(meta / "anchordream_provenance.json", {
            **self.provenance(), "trajectories": [{"id": t.id, **t.provenance} for t in trajectories]})
        self._mark("write", time.perf_counter() - started, dataset=str(target), episodes=len(trajectories))
        return Path(path)

    def run(self, stages: tuple[str, ...] = STAGES, force: bool = False) -> dict[str, Any]:
        """Run ``stages`` in order; returns what each stage did (``"skipped"`` if up to date)."""
        unknown = [s for s in stages if s not in STAGES]
        if unknown:
            raise AnchorDreamError(f"unknown stage(s) {unknown}; stages: {', '.join(STAGES)}")
        done: dict[str, Any] = {}
        for stage in STAGES:
            if stage in stages:
                result = getattr(self, stage)(force=force)
                done[stage] = "skipped (up to date)" if result is None else result
        return done
