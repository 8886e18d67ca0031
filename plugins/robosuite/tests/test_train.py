"""`anchordream train` on the recorded seeds: real robosuite videos paired with our Panda renders
from the same (imported) cameras, a tiny random Cosmos model on the CPU, two steps."""

from __future__ import annotations

import json
import math

import pytest
import yaml

pytest.importorskip("anchordream_cosmos", reason="the cosmos plugin is not installed")


def test_train_runs_on_robosuite_video_render_pairs(lift, tmp_path, capsys):
    from anchordream.cli import main
    from anchordream.config import load_manifest
    from anchordream.stages import RunContext
    from anchordream.stages.training_data import training_pairs
    from anchordream_cosmos.tiny import build_tiny_model

    out, _ = lift
    build_tiny_model(tmp_path / "model", seed=0)
    manifest = {
        "version": 1, "name": "robosuite-train", "task": "lift the red cube",
        "seed": {"reader": "lerobot", "path": str(out / "lerobot"), "episodes": [0],
                 "params": {"cameras": {"agentview": "observation.images.agentview",
                                        "robot0_eye_in_hand": "observation.images.robot0_eye_in_hand"}}},
        "embodiment": {"name": "panda"},
        "cameras": [{"name": "agentview", "calibration": str(out / "cameras" / "agentview.yaml")},
                    {"name": "robot0_eye_in_hand", "calibration": str(out / "cameras" / "robot0_eye_in_hand.yaml"),
                     "attach_to": "panda_hand"}],
        "render": {"renderer": "mujoco"},
        "backbone": {"name": "cosmos", "model": str(tmp_path / "model"),
                     "params": {"device": "cpu", "trajectory_length": 16, "safety_checker": "none"},
                     "generation": {"window": 9, "steps": 2, "guidance": 1.0}},
        "train": {"steps": 2, "learning_rate": 1e-3, "batch_size": 1, "output": str(tmp_path / "train"),
                  # two steps encode two windows: no latent cache of all ~90 windows first
                  "params": {"checkpoint_every": 2, "latent_cache": False}},
    }
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(manifest))

    (pair,) = training_pairs(RunContext.from_manifest(load_manifest(path)))
    assert pair.real.shape == pair.render.shape and pair.real.shape[0] > 9
    assert pair.render.any() and pair.real.std() > 10   # the robot is drawn; the real view is a scene

    assert main(["train", str(path)]) == 0
    log = json.loads((tmp_path / "train" / "loss.json").read_text())
    assert log["steps"] == [1, 2] and all(math.isfinite(v) for v in log["loss"])
    assert "trained 2/2 steps" in capsys.readouterr().out
