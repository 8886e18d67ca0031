"""Episodes per minute of `synthesize` with `executor: process` and `executor: ray`, here.

The tiny task of the tests (one scripted PiPER seed, the tiny random Cosmos model on the CPU,
one 32x32 camera) with ``--per-seed`` trajectories, synthesized from scratch (expand, then
render, generate and write streamed into one another, as `anchordream synthesize` runs them)
in a fresh process per executor and repeat, so each pays its own start: worker processes for
``process``; for ``ray`` a local Ray (``ray.init``) and the model-holding actor. ``--staged``
also runs each executor stage by stage (each stage waiting for the one before, as before
streaming). Printed per executor and mode: episodes per minute of the whole run (median, and
the lowest and highest of the repeats), of the run once the executor is up (Ray's start left
out), the seconds of the executor's start and of each stage (streamed: from the stream's start
to the stage's last item, so they overlap), and ray's overhead against process (negative: ray
took less time).

    MUJOCO_GL=egl .venv/bin/python benchmarks/executors.py [--per-seed 8] [--repeats 3] [--workers 2] [--staged]
                                                       [--actor-cpus 0]

Ray runs each actor with ``OMP_NUM_THREADS`` = its CPUs (at least 1); the process executor's generate
stage runs in the driver with torch's default threads (all cores). On a machine shared with
other work that default was 7x slower here (generate 99 s against 5 s), so compare with
``OMP_NUM_THREADS=1`` set for both to see the executors' own cost.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def write_task(root: Path, per_seed: int) -> str:
    """The tests' tiny task (tests/conftest.py) in ``root``; the manifest's text."""
    spec = importlib.util.spec_from_file_location("anchordream_core_conftest", ROOT / "tests" / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = module.write_tiny_task(root).read_text()
    return text.replace("per_seed: 2", f"per_seed: {per_seed}")


def child(manifest: str, mode: str) -> None:
    """One synthesize run, timed: prints a JSON line."""
    from anchordream.pipeline import STAGES, Pipeline

    started = time.perf_counter()
    pipeline = Pipeline.from_manifest(manifest)
    pipeline.run_context.executor()          # the executor's start: ray.init for ray, nothing for process
    up = time.perf_counter()
    if mode == "streamed":
        pipeline.run()
    else:
        for stage in STAGES:
            pipeline.run((stage,))
    ended = time.perf_counter()
    episodes = len(json.loads((pipeline.out / "generated" / "index.json").read_text()))
    stages = {name: entry["seconds"] for name, entry in pipeline.record["stages"].items()}
    print(json.dumps({"episodes": episodes, "total_s": ended - started, "after_start_s": ended - up,
                      "start_s": up - started, "stages": stages}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-seed", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2, help="processes / Ray CPUs")
    parser.add_argument("--staged", action="store_true", help="also run stage by stage")
    parser.add_argument("--actor-cpus", type=float, default=0,
                        help="ray: num_cpus_per_actor (1: the actor keeps a CPU, as before 0119bb7)")
    args = parser.parse_args()
    executions = {"process": f"{{executor: process, workers: {args.workers}}}",
                  "ray": f"{{executor: ray, params: {{num_cpus: {args.workers}, actors: 1, "
                         f"num_cpus_per_actor: {args.actor_cpus:g}}}}}"}
    modes = ["streamed", "staged"] if args.staged else ["streamed"]
    runs = [(name, mode) for mode in modes for name in executions]
    results: dict[tuple[str, str], list[dict]] = {run: [] for run in runs}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        text = write_task(root, args.per_seed)
        for repeat in range(args.repeats):
            for name, mode in runs:   # interleaved: load changes hit all alike
                manifest = root / f"{name}-{mode}-{repeat}.yaml"
                manifest.write_text(text.replace("execution: {executor: serial}", f"execution: {executions[name]}")
                                    .replace("output: {path: out}", f"output: {{path: {manifest.stem}}}"))
                done = subprocess.run([sys.executable, __file__, "--child", str(manifest), mode], capture_output=True,
                                      text=True, check=False)
                if done.returncode != 0:
                    sys.exit(f"{name} ({mode}) failed:\n{done.stderr[-3000:]}")
                results[(name, mode)].append(json.loads(done.stdout.strip().splitlines()[-1]))

    print(f"tiny task, {args.per_seed} trajectories per seed, {args.workers} workers, ray actor CPUs "
          f"{args.actor_cpus:g}, "
          f"median [lowest, highest] of {args.repeats} runs")
    rates = {}
    for (name, mode), found in results.items():
        episodes = found[0]["episodes"]
        per_minute = sorted(60 * episodes / r["total_s"] for r in found)
        total = statistics.median(r["total_s"] for r in found)
        after = statistics.median(r["after_start_s"] for r in found)
        rates[(name, mode)] = (60 * episodes / total, 60 * episodes / after)
        stages = ", ".join(f"{s} {statistics.median(r['stages'][s] for r in found):.1f}" for s in found[0]["stages"])
        print(f"  {name:8s} {mode:8s} {episodes} episodes: {rates[(name, mode)][0]:6.1f} episodes/min whole run "
              f"[{per_minute[0]:.1f}, {per_minute[-1]:.1f}] ({total:.1f} s), {rates[(name, mode)][1]:6.1f} once "
              f"started ({after:.1f} s); seconds: start {statistics.median(r['start_s'] for r in found):.1f}, "
              f"{stages}")
    for mode in modes:
        for i, what in enumerate(("whole run", "once started")):
            overhead = 100 * (rates[("process", mode)][i] / rates[("ray", mode)][i] - 1)
            print(f"  ray overhead, {mode}, {what}: {overhead:+.1f}% time")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        child(sys.argv[2], sys.argv[3])
    else:
        main()
