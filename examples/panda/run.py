"""The Panda task on this CPU: scripted robomimic demos (OSC_POSE actions) expanded, rendered
robot-only and written as a LeRobot dataset in the demos' own action space. No video model:
the renders stand in for the generated videos.

    MUJOCO_GL=egl .venv/bin/python examples/panda/run.py [--out panda-output] [--episodes 2]

Writes OUT/seed/demo.hdf5 (the robomimic file), OUT/manifest.yaml (manifest.yaml next to this
file, made CPU-sized), OUT/output (trajectories, renders) and OUT/output/dataset (LeRobot).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from seed_demos import make_seed_data

from anchordream.pipeline import Pipeline
from anchordream.stages import write as write_stage

HERE = Path(__file__).resolve().parent


def cpu_manifest(per_seed: int) -> dict:
    """The example manifest with small cameras, few trajectories, and no backbone to load."""
    manifest = yaml.safe_load((HERE / "manifest.yaml").read_text())
    manifest["cameras"] = [{"name": "left", "width": 96, "height": 72, "fovy": 50,
                            "position": [0.5, 0.9, 0.55], "look_at": [0.45, 0.0, 0.2]}]
    manifest["expand"]["per_seed"] = per_seed
    manifest["execution"] = {"executor": "serial"}
    manifest.pop("backbone")
    return manifest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("panda-output"))
    parser.add_argument("--episodes", type=int, default=2, help="scripted seed demos")
    parser.add_argument("--per-seed", type=int, default=2, help="new trajectories per seed demo")
    args = parser.parse_args()
    started = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    make_seed_data(args.out / "seed" / "demo.hdf5", args.episodes)
    manifest = args.out / "manifest.yaml"
    manifest.write_text(yaml.safe_dump(cpu_manifest(args.per_seed), sort_keys=False))
    pipeline = Pipeline.from_manifest(manifest, stages=("expand", "render", "write"))
    for stage, result in pipeline.run(stages=("expand", "render")).items():
        print(f"{stage}: {result}")
    # the renders stand in for the video model's output
    generated = pipeline.out / "generated"
    generated.mkdir(exist_ok=True)
    trajectories = pipeline.trajectories()
    for traj in trajectories:
        shutil.copyfile(pipeline.out / "renders" / f"{traj.id}.mp4", generated / f"{traj.id}.mp4")
    dataset = write_stage.write(pipeline.run_context, trajectories, {"example": "panda"}, replace_ours=True)
    actions = np.concatenate([write_stage.state_and_action(t, pipeline.run_context.embodiment)["action"]
                              for t in trajectories])
    print(f"write: {len(trajectories)} episodes in {dataset}; OSC_POSE inputs within "
          f"[{actions[:, :6].min():.2f}, {actions[:, :6].max():.2f}] (limits +/-1)")
    print(f"{time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
