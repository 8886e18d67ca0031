"""Expansion on scripted and teleop-like seeds, PiPER and Panda, at +-5 and +-10 cm: time,
acceptance and how the expanded motion compares with its seeds.

    python benchmarks/expand.py [--seeds 50] [--per-seed 10] [--workers N]
                                [--robots piper panda] [--styles scripted teleop] [--ranges 0.05 0.10]

Seeds come from anchordream/demo/seed_demos.py: ``scripted`` stops at every waypoint (15
fps), ``teleop`` keeps moving through them with sensor noise and repeated frames (30 fps).
The chain is the default one: segment -> perturb_keystates (+/-range, +/-0.3 rad) -> stitch
-> ik -> retime -> feasibility, through the process executor. Per configuration it prints:

- wall seconds (goal: 50 seeds x 10 under 60 s) and accepted (goal >= 90 %);
- drag: how far a held object moves horizontally within 3 cm of its grasp height, mean and
  max over the accepted trajectories (goal <= 5 mm), and the largest of the seeds'; slide:
  the same for the open gripper after a release, max;
- junction: the largest frame-to-frame TCP velocity change at a segment boundary over the
  seeds' own 99th percentile of that change (goal <= 1.5), the largest over all accepted
  trajectories and the 99th percentile of the per-trajectory largest;
- jerk: the 99th percentile of TCP jerk over all accepted frames over the seeds' (goal <= 2);
- velocity rejections left after retiming (goal 0), and what retiming changed.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from manifests import write_expansion_manifest

FPS = {"scripted": 15, "teleop": 30}


def measure(robot: str, style: str, span: float, args, tmp: Path) -> dict:
    from anchordream.config import load_manifest
    from anchordream.demo.seed_demos import make_seed_data
    from anchordream.expand import motion_quality as mq
    from anchordream.plugins import get_manager
    from anchordream.stages import RunContext
    from anchordream.stages.expand import expand
    from anchordream.trajectory import load_trajectories

    name = f"{robot}-{style}"
    seed = tmp / f"seed-{name}"
    if not seed.exists():
        make_seed_data(seed, episodes=args.seeds, seed=0, fps=FPS[style], style=style, robot=robot)
    out = tmp / f"out-{name}-{span}"
    path = write_expansion_manifest(tmp / f"{name}-{span}.yaml", name="bench-expand", reader="lerobot",
                                    seed=seed, robot=robot, per_seed=args.per_seed,
                                    perturb={"range": span, "yaw": 0.3}, workers=args.workers, out=out)
    started = time.perf_counter()
    report = expand(RunContext.from_manifest(load_manifest(path)))
    wall = time.perf_counter() - started

    emb = get_manager().create("embodiment", robot)
    seeds = load_trajectories(out / "expand" / "seeds")
    accepted = load_trajectories(out / "trajectories")
    seed_tcp = [mq.tcp_positions(emb, s) for s in seeds]
    tcp = [mq.tcp_positions(emb, t) for t in accepted]
    fps = seeds[0].fps
    seed_change = np.percentile(np.concatenate([mq.velocity_changes(p, fps) for p in seed_tcp]), 99)
    seed_jerk = np.percentile(np.concatenate([mq.jerk(p, fps) for p in seed_tcp]), 99)
    drag = [mq.held_drag(t, p) for t, p in zip(accepted, tcp)] or [np.nan]
    junction = [mq.junction_velocity_change(t, p) for t, p in zip(accepted, tcp)] or [np.nan]
    jerk = np.percentile(np.concatenate([mq.jerk(p, fps) for p in tcp]), 99) if tcp else np.nan
    return {
        "config": f"{robot:<6} {style:<8} +-{100 * span:.0f} cm", "wall": wall,
        "accepted": report["accepted"], "generated": report["generated"],
        "rejected": report["rejected"], "retime": report.get("counts", {}),
        "seed_drag": max(mq.held_drag(s, p) for s, p in zip(seeds, seed_tcp)),
        "drag_mean": float(np.mean(drag)), "drag_max": float(np.max(drag)),
        "slide": max((mq.release_slide(t, p) for t, p in zip(accepted, tcp)), default=np.nan),
        "junction": float(np.max(junction)) / seed_change,
        "junction_p99": float(np.percentile(junction, 99)) / seed_change, "jerk": jerk / seed_jerk,
        "seed_cleaning": report.get("seed_cleaning", {}).get("summary", {}),
        "operators": report["seconds"]["operators (summed over workers)"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--per-seed", type=int, default=10)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--robots", nargs="+", default=["piper", "panda"])
    parser.add_argument("--styles", nargs="+", default=["scripted", "teleop"])
    parser.add_argument("--ranges", nargs="+", type=float, default=[0.05, 0.10])
    args = parser.parse_args()

    print(f"{args.seeds} seeds x {args.per_seed} per configuration, {args.workers} workers, "
          f"{os.cpu_count()} CPUs")
    print(f"{'configuration':<24} {'wall s':>7} {'accepted':>9} {'drag mm mean/max':>17} "
          f"{'seed drag':>9} {'slide mm':>8} {'junction max/p99':>16} {'jerk':>5}  rejected / retimed")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for robot in args.robots:
            for style in args.styles:
                for span in args.ranges:
                    r = measure(robot, style, span, args, Path(tmp))
                    rows.append(r)
                    share = 100 * r["accepted"] / max(r["generated"], 1)
                    print(f"{r['config']:<24} {r['wall']:7.1f} {share:8.1f}% "
                          f"{1000 * r['drag_mean']:8.2f}/{1000 * r['drag_max']:<8.2f} "
                          f"{1000 * r['seed_drag']:9.2f} {1000 * r['slide']:8.2f} "
                          f"{r['junction']:8.2f}/{r['junction_p99']:<7.2f} "
                          f"{r['jerk']:5.2f}  "
                          f"{r['rejected'] or 'none'} / {r['retime'] or 'nothing'}"
                          + (f"  seeds cleaned: {r['seed_cleaning']}" if r["seed_cleaning"] else ""),
                          flush=True)
    print("goals: wall < 60 s at 50 x 10, accepted >= 90 %, drag <= 5 mm, junction <= 1.5 x the "
          "seeds' 99th percentile velocity change, jerk p99 <= 2 x the seeds', no velocity rejections")
    slowest = max(rows, key=lambda r: r["wall"])
    ops = slowest["operators"]
    total = sum(ops.values()) or 1.0
    print(f"operator seconds (summed over workers) of the slowest, {slowest['config'].strip()}:")
    for name, seconds in sorted(ops.items(), key=lambda kv: -kv[1]):
        print(f"  {name:<18} {seconds:7.2f} s  ({100 * seconds / total:4.1f} %)")


if __name__ == "__main__":
    main()
