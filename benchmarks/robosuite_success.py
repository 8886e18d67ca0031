"""Task success of expanded trajectories in robosuite: scripted seeds -> expand -> replay.

    python benchmarks/robosuite_success.py [--tasks Lift Stack PickPlaceCan] [--seeds 10]
                                           [--per-seed 10] [--range 0.05] [--workers N]

Per task: the scripted policy records ``--seeds`` successful demos (robomimic HDF5, no
cameras; its success rate over the seeds it tried is printed); the project's expand stage
runs on them through a manifest (segment -> perturb_keystates +/-range -> stitch -> ik ->
retime -> feasibility, the table plane at the task's table in the base frame); every accepted
trajectory is replayed in its task with its objects placed at its perturbed key states
(anchordream_robosuite.evaluate) and counted successful when the task's success check
holds. Fixtures are not moved: PickPlaceCan perturbs the can (object0), not its bin.

The last column is MimicGen's published data-generation success rate for the closest task
(see MIMICGEN below for the source), for orientation only: MimicGen replays delta-pose
actions of human demos under OSC with action noise and plans transitions; here scripted
seeds are replayed as joint trajectories.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from manifests import write_expansion_manifest  # noqa: E402

#: MimicGen's data generation success rates (Mandlekar et al., CoRL 2023, arXiv 2310.17596,
#: the appendix's data generation results), task -> (MimicGen task, percent). The figures were
#: not reachable from this machine's reference search (only the paper's first page is stored),
#: so they read n/a until someone copies them from the paper; MimicGen has no Lift task, and
#: its Pick Place is the four-object task, the Can alone is the closest.
MIMICGEN = {"Lift": ("(no Lift task)", None), "Stack": ("Stack D0", None), "PickPlaceCan": ("Pick Place D0", None)}


def run_task(task: str, args, root: Path) -> dict:
    from anchordream.config import load_manifest
    from anchordream.stages import RunContext
    from anchordream.stages.expand import NothingAccepted, expand
    from anchordream.trajectory import load_trajectories
    from anchordream_robosuite.evaluate import evaluate
    from anchordream_robosuite.record import record
    from anchordream_robosuite.scene import table_height, task_spec

    folder = root / task
    started = time.perf_counter()
    rec = record(task, folder / "seed", episodes=args.seeds, cameras=(), lerobot=False, log=lambda *_: None)
    t_record = time.perf_counter() - started
    manifest = write_expansion_manifest(
        folder / "manifest.yaml", name=f"robosuite-{task}", reader="robomimic",
        seed=rec["outputs"]["robomimic"], robot="panda", per_seed=args.per_seed,
        perturb={"range": args.range, "objects": list(task_spec(task).movable)},
        feasibility={"table_height": table_height(task)}, workers=args.workers, out=folder / "out")
    started = time.perf_counter()
    run = RunContext.from_manifest(load_manifest(manifest))
    try:
        report = expand(run)
    except NothingAccepted:
        report = json.loads((folder / "out" / "expand" / "report.json").read_text())
    t_expand = time.perf_counter() - started
    accepted = load_trajectories(folder / "out" / "trajectories") if report["accepted"] else []
    seeds = {t.id: t for t in load_trajectories(folder / "out" / "expand" / "seeds")}
    started = time.perf_counter()
    outcomes = evaluate(task, rec["outputs"]["robomimic"], accepted, seeds)
    t_eval = time.perf_counter() - started
    return {"task": task, "seeds": rec["recorded"], "scripted_success": rec["success_rate"],
            "scripted_attempts": len(rec["attempts"]), "generated": report["generated"],
            "accepted": report["accepted"], "rejected": report["rejected"],
            "successful": sum(o.success for o in outcomes),
            "seconds": {"record": round(t_record, 1), "expand": round(t_expand, 1), "replay": round(t_eval, 1)}}


def print_table(rows: list[dict]) -> None:
    head = f"{'task':<13} {'seeds':>9} {'generated':>9} {'accepted':>9} {'successful':>17} {'rejected':<34} MimicGen"
    print(head)
    print("-" * len(head))
    for r in rows:
        seeds = f"{r['seeds']} ({r['scripted_success']:.0%})"
        ok = f"{r['successful']} ({r['successful'] / r['generated']:.0%} gen)" if r["generated"] else "0"
        rejected = ", ".join(f"{k} {v}" for k, v in r["rejected"].items()) or "-"
        name, rate = MIMICGEN.get(r["task"], ("", None))
        mg = f"{name}: {rate:.1f}%" if rate is not None else f"{name}: n/a"
        print(f"{r['task']:<13} {seeds:>9} {r['generated']:>9} {r['accepted']:>9} {ok:>17} {rejected:<34} {mg}")
    print("\nseeds: scripted demos kept (scripted success rate over the seeds tried); successful: "
          "accepted trajectories whose replay succeeded (share of generated)")
    for r in rows:
        s = r["seconds"]
        print(f"{r['task']}: record {s['record']} s, expand {s['expand']} s, replay {s['replay']} s")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=["Lift", "Stack", "PickPlaceCan"])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--per-seed", type=int, default=10)
    parser.add_argument("--range", type=float, default=0.05)
    parser.add_argument("--workers", type=int, default=max(1, min(4, os.cpu_count() or 1)))
    parser.add_argument("--out", type=Path, default=None, help="keep the outputs here")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows as JSON")
    args = parser.parse_args(argv)
    try:
        import robosuite  # noqa: F401
    except ImportError:
        print("robosuite is not installed: pip install --no-deps robosuite==1.5.2 (make setup does)")
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        root = args.out or Path(tmp)
        rows = []
        for task in args.tasks:
            rows.append(run_task(task, args, root))
            print(f"done {task}: {json.dumps(rows[-1])}", file=sys.stderr, flush=True)
        print_table(rows)
        if args.json:
            args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
