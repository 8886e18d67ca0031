"""Episodes per minute of `synthesize` with `executor: process` and `executor: ray`, here.

The tiny task of the tests (one scripted PiPER seed, the tiny random Cosmos model on the CPU,
one 32x32 camera) with ``--per-seed`` trajectories, synthesized from scratch (expand, render,
generate, write) in a fresh process per executor and repeat, so each pays its own start:
worker processes for ``process``; for ``ray`` a local Ray (``ray.init``) and the model-holding
actor. Printed per executor: episodes per minute of the whole run, and of the run once the
executor is up (Ray's start left out), the seconds of each stage, and ray's overhead against
process on each (negative: ray took less time).

    MUJOCO_GL=egl .venv/bin/python benchmarks/executors.py [--per-seed 8] [--repeats 2] [--workers 2]

Ray runs each actor with ``OMP_NUM_THREADS`` = its CPUs (1); the process executor's generate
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


def child(manifest: str) -> None:
    """One synthesize run, timed: prints a JSON line."""
    from anchordream.pipeline import Pipeline

    started = time.perf_counter()
    pipeline = Pipeline.from_manifest(manifest)
    pipeline.run_context.executor()          # the executor's start: ray.init for ray, nothing for process
    up = time.perf_counter()
    pipeline.run()
    ended = time.perf_counter()
    episodes = len(json.loads((pipeline.out / "generated" / "index.json").read_text()))
    stages = {name: entry["seconds"] for name, entry in pipeline.record["stages"].items()}
    print(json.dumps({"episodes": episodes, "total_s": ended - started, "after_start_s": ended - up,
                      "stages": stages}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-seed", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2, help="processes / Ray CPUs")
    args = parser.parse_args()
    executions = {"process": f"{{executor: process, workers: {args.workers}}}",
                  "ray": f"{{executor: ray, params: {{num_cpus: {args.workers}, actors: 1}}}}"}
    results: dict[str, list[dict]] = {name: [] for name in executions}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        text = write_task(root, args.per_seed)
        for repeat in range(args.repeats):
            for name, execution in executions.items():   # interleaved: load changes hit both alike
                manifest = root / f"{name}-{repeat}.yaml"
                manifest.write_text(text.replace("execution: {executor: serial}", f"execution: {execution}")
                                    .replace("output: {path: out}", f"output: {{path: {name}-{repeat}}}"))
                done = subprocess.run([sys.executable, __file__, "--child", str(manifest)], capture_output=True,
                                      text=True, check=False)
                if done.returncode != 0:
                    sys.exit(f"{name} failed:\n{done.stderr[-3000:]}")
                results[name].append(json.loads(done.stdout.strip().splitlines()[-1]))

    print(f"tiny task, {args.per_seed} trajectories per seed, {args.workers} workers, "
          f"median of {args.repeats} runs")
    rates = {}
    for name, runs in results.items():
        episodes = runs[0]["episodes"]
        total = statistics.median(r["total_s"] for r in runs)
        after = statistics.median(r["after_start_s"] for r in runs)
        rates[name] = (60 * episodes / total, 60 * episodes / after)
        stages = ", ".join(f"{s} {statistics.median(r['stages'][s] for r in runs):.1f}" for s in runs[0]["stages"])
        print(f"  {name:8s} {episodes} episodes: {rates[name][0]:6.1f} episodes/min whole run ({total:.1f} s), "
              f"{rates[name][1]:6.1f} once started ({after:.1f} s); seconds per stage: {stages}")
    for i, what in enumerate(("whole run", "once started")):
        print(f"  ray overhead, {what}: {100 * (rates['process'][i] / rates['ray'][i] - 1):+.1f}% time")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        child(sys.argv[2])
    else:
        main()
