"""The expansion stage: K new trajectories per seed demo, in parallel, with a report.

Seeds come from :func:`~anchordream.stages.seeds.read_seeds` and are prepared once in this
process by the operators up to the last ``segment`` (segmenting needs no randomness); the rest of the chain
runs K times per seed, in worker processes through the manifest's executor, trajectory k of
seed i drawing from ``numpy.random.default_rng([expand.seed, i, k])`` so the result does not
depend on the number of workers or their order.

Outputs, each written to a temporary name and renamed into place once complete:

- ``<output>/trajectories/<seed id>-x<k>.safetensors``: the accepted trajectories (what
  ``anchordream render`` reads);
- ``<output>/expand/seeds/``: the segmented seed demos (with their key states);
- ``<output>/expand/report.json``: generated, accepted and rejected per reason, in total and
  per seed, notes (segmentation fallbacks), seconds per operator;
- ``<output>/expand/paths.png``: seed and expanded TCP paths from above with their key states.

When no trajectory survives, the report is still written and :class:`NothingAccepted`
(exit code 3) says which reasons rejected them.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import atomic
from ..errors import AnchorDreamError
from ..expand.base import ExpandContext
from ..plugins import get_manager
from ..trajectory import Trajectory, save_trajectories
from .seeds import read_seeds_report

TRAJECTORIES = "trajectories"
STAGE = "expand"
REPORT = "report.json"
PLOT = "paths.png"

#: what to change when a reason rejects everything
ADVICE = {
    "ik_error": "reduce perturb_keystates.range (objects moved out of reach) or raise ik.max_joint_step",
    "joint_limits": "reduce perturb_keystates.range or .yaw",
    "velocity_limits": "add the retime operator after ik, or lower stitch.max_speed / max_turn_rate",
    "acceleration_limits": "lower stitch.max_speed or raise feasibility.max_acceleration",
    "discontinuity": "add stitch after perturb_keystates / recombine",
    "tcp_acceleration": "add stitch (junctions) and retime, or raise feasibility.max_tcp_acceleration",
    "tcp_jerk": "add stitch (junctions), or raise feasibility.max_tcp_jerk for noisy seeds",
    "gripper_range": "check the reader's gripper mapping (seed.params) against the embodiment's max opening",
    "gripper_rate": "raise feasibility.max_gripper_speed if the gripper is that fast",
    "self_collision": "reduce perturb_keystates.range or .yaw",
    "table_collision": "check the seed's grasp height and feasibility.table_height",
}


class NothingAccepted(AnchorDreamError):
    """Every expanded trajectory was rejected; the report says why."""

    exit_code = 3


@dataclass
class ExpandJob:
    """Everything a worker needs to expand one seed (picklable)."""

    seed_index: int
    seeds: list[Trajectory]
    per_seed: int
    random_seed: int
    embodiment: Any
    operators: list[tuple[str, dict]]


_cache: dict[str, Any] = {}


def _built(key: str, build):
    # a worker expands many seeds: keep the embodiment (its pinocchio model) and operators
    if key not in _cache:
        _cache[key] = build()
    return _cache[key]


def build_operators(specs: list[tuple[str, dict]]) -> list:
    manager = get_manager()
    return [manager.create("operator", name, **params) for name, params in specs]


def run_job(job: ExpandJob) -> dict[str, Any]:
    """Expand one seed ``per_seed`` times; returns its accepted trajectories and counts."""
    robot = job.embodiment
    emb = _built(json.dumps(["embodiment", robot.name, str(robot.source), str(robot.urdf_path)]), lambda: robot)
    ops = _built(json.dumps(job.operators, sort_keys=True, default=str),
                 lambda: build_operators(job.operators))
    seed = job.seeds[job.seed_index]
    context = ExpandContext(rng=np.random.default_rng(), embodiment=emb, seeds=job.seeds)
    accepted: list[Trajectory] = []
    for k in range(job.per_seed):
        entropy = [job.random_seed, job.seed_index, k]
        context.rng = np.random.default_rng(entropy)
        out = [seed]
        for op, (name, _) in zip(ops, job.operators):
            started = time.perf_counter()
            out = op(out, context)
            if name != "ik":  # ik times itself
                context.timings[name] += time.perf_counter() - started
            if not out:
                break
        for j, traj in enumerate(out):
            prov = json.loads(json.dumps(traj.provenance))
            prov.update(seed_id=seed.id, random_seed=entropy)
            suffix = f"-{j}" if len(out) > 1 else ""
            accepted.append(traj.replace(id=f"{seed.id}-x{k:03d}{suffix}", provenance=prov))
    return {"seed": seed.id, "generated": job.per_seed, "accepted": accepted,
            "rejected": dict(context.rejections), "notes": context.notes, "counts": dict(context.counts),
            "timings": dict(context.timings)}


def expand(run) -> dict[str, Any]:
    """Run the expansion stage of ``run``; writes the outputs and returns the report."""
    manifest = run.manifest
    started = time.perf_counter()
    specs = [(op.name, dict(op.params)) for op in manifest.expand.operators]
    if not specs:
        raise AnchorDreamError("expand.operators is empty; list e.g. segment, perturb_keystates, "
                               "stitch, ik, feasibility")
    names = [n for n, _ in specs]
    emb = run.embodiment
    ops = build_operators(specs)  # validates every operator's parameters before any work
    seeds, cleaning = read_seeds_report(run)

    # operators up to the last `segment` prepare each seed once, here
    split = len(names) - names[::-1].index("segment") if "segment" in names else 0
    prep = ExpandContext(rng=np.random.default_rng([manifest.expand.seed]), embodiment=emb)
    for op in ops[:split]:
        seeds = op(seeds, prep)

    jobs = [ExpandJob(i, seeds, manifest.expand.per_seed, manifest.expand.seed, emb, specs[split:])
            for i in range(len(seeds))]
    executor = run.executor()
    results = executor.map(run_job, jobs, description="expanding")

    accepted = [t for r in results for t in r["accepted"]]
    rejected: Counter = Counter()
    timings: Counter = Counter()
    counts: Counter = Counter()
    for r in results:
        rejected.update(r["rejected"])
        timings.update(r["timings"])
        counts.update(r["counts"])
    notes = list(dict.fromkeys([*(f"seed {s.id} left out on read: {s.rejected}" for s in cleaning.seeds
                                  if s.rejected), *prep.notes, *(n for r in results for n in r["notes"])]))
    generated = sum(r["generated"] for r in results)
    report = {
        "task": manifest.name, "embodiment": emb.name, "seed_source": str(manifest.seed.path),
        "per_seed": manifest.expand.per_seed, "random_seed": manifest.expand.seed,
        "operators": [{"name": n, "params": p} for n, p in specs],
        "generated": generated, "accepted": len(accepted),
        "rejected": dict(sorted(rejected.items())),
        "counts": {k: round(v, 3) for k, v in sorted(counts.items())},
        "seeds": [{"id": r["seed"], "generated": r["generated"], "accepted": len(r["accepted"]),
                   "rejected": dict(sorted(r["rejected"].items()))} for r in results],
        "notes": notes,
        "seed_cleaning": cleaning.to_json(),
        "seconds": {"total": round(time.perf_counter() - started, 3),
                    "operators (summed over workers)": {k: round(v, 3) for k, v in sorted(timings.items())},
                    "workers": getattr(executor, "workers", 1)},
    }

    out = manifest.output.path
    from ..expand.plot import plot_paths

    with atomic.replacing_dir(out / TRAJECTORIES) as traj_dir, atomic.replacing_dir(out / STAGE) as stage_dir:
        save_trajectories(accepted, traj_dir)
        save_trajectories(seeds, stage_dir / "seeds")
        plot_paths(seeds, accepted, emb, stage_dir / PLOT,
                   title=f"{manifest.name}: {len(accepted)} of {generated} accepted")
        atomic.write_json(stage_dir / REPORT, report)
    report["outputs"] = {"trajectories": str(out / TRAJECTORIES), "report": str(out / STAGE / REPORT),
                         "plot": str(out / STAGE / PLOT)}
    if not accepted:
        reasons = ", ".join(f"{k} ({v})" for k, v in rejected.most_common()) or "no output"
        advice = ADVICE.get(rejected.most_common(1)[0][0], "") if rejected else ""
        raise NothingAccepted(f"all {generated} expanded trajectories were rejected: {reasons}"
                              + (f"; {advice}" if advice else "") + f" (report: {out / STAGE / REPORT})")
    return report
