"""The SO-101 task on this CPU: scripted demos recorded in LeRobot's SO-101 units, expanded
and rendered robot-only from the SO-101's front and wrist cameras (no video model).

    MUJOCO_GL=egl .venv/bin/python examples/so101/run.py [--out so101-output] [--episodes 2]

Writes OUT/seed (the LeRobot dataset), OUT/manifest.yaml (manifest.yaml next to this file,
made CPU-sized) and OUT/output (the expanded trajectories and the renders).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from seed_demos import make_seed_data  # noqa: E402  (this example's own seed script)

import anchordream  # noqa: E402
from anchordream.pipeline import Pipeline  # noqa: E402

HERE = Path(__file__).resolve().parent


def cpu_manifest(per_seed: int) -> dict:
    """The example manifest with small cameras, few trajectories, and no backbone to load."""
    manifest = yaml.safe_load((HERE / "manifest.yaml").read_text())
    manifest["seed"].pop("params")   # the scripted demos have no camera videos
    robot = anchordream.embodiment("so101")
    manifest["cameras"] = [c.model_dump(exclude_none=True) | {"width": 96, "height": 72}
                           for c in robot.default_cameras if c.name in manifest["cameras"]]
    manifest["expand"]["per_seed"] = per_seed
    manifest.pop("backbone")
    manifest["output"] = {"path": "output"}
    return manifest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("so101-output"))
    parser.add_argument("--episodes", type=int, default=2, help="scripted seed demos")
    parser.add_argument("--fps", type=int, default=10, help="of the demos (LeRobot records at 30)")
    parser.add_argument("--per-seed", type=int, default=1, help="new trajectories per seed demo")
    args = parser.parse_args()
    started = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    make_seed_data(args.out / "seed", args.episodes, fps=args.fps)
    manifest = args.out / "manifest.yaml"
    manifest.write_text(yaml.safe_dump(cpu_manifest(args.per_seed), sort_keys=False))
    pipeline = Pipeline.from_manifest(manifest, stages=("expand", "render"))
    done = pipeline.run(stages=("expand", "render"))
    expand, render = done["expand"], done["render"]
    if isinstance(expand, dict):  # else "skipped (up to date)": an earlier run did it
        expand = f"{expand['accepted']} of {expand['generated']} trajectories accepted, rejected {expand['rejected']}"
    if isinstance(render, dict):
        render = f"{render['rendered_now']} robot-only videos ({', '.join(render['cameras'])})"
    print(f"expand: {expand}\nrender: {render} in {pipeline.out / 'renders'}")
    print(f"{time.perf_counter() - started:.0f} s; renders and trajectories in {pipeline.out}")


if __name__ == "__main__":
    main()
