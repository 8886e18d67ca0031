"""`anchordream train`: LoRA fine-tuning on (real video, render) pairs of real seed demos.

Two scripted PiPER demos with a real top-camera video, a tiny random Cosmos model (stock
transformer, expanded at load), MuJoCo renders of the same trajectories.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from safetensors.numpy import load_file

from anchordream.generation import GenerationSettings
from anchordream.cli import main

WINDOW = 9


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    """A folder with the seed dataset, the tiny model and a manifest writer."""
    from anchordream.demo.seed_demos import make_seed_data
    from anchordream_cosmos.tiny import build_tiny_model

    root = tmp_path_factory.mktemp("train")
    make_seed_data(root / "seed", episodes=2, seed=0, fps=8, image_size=32)
    build_tiny_model(root / "model", seed=0)
    return root


def write_manifest(root, name="m.yaml", *, output="train", steps=4, cameras=None, model="model", **params):
    manifest = {
        "version": 1, "name": "train-test", "task": "pick up the cube and place it on the target",
        "seed": {"reader": "lerobot", "path": "seed",
                 "params": {"cameras": {"top": "observation.images.top"} if cameras is None else cameras}},
        "embodiment": {"name": "piper"},
        "cameras": [{"name": "top", "width": 64, "height": 64, "fovy": 60,
                     "position": [0.3, 0.0, 0.8], "look_at": [0.3, 0.0, 0.0]}],
        "render": {"renderer": "mujoco"},
        "backbone": {"name": "cosmos", "model": model, "params": {"device": "cpu", "trajectory_length": 16},
                     "generation": {"window": WINDOW, "steps": 2, "guidance": 1.0}},
        "train": {"steps": steps, "learning_rate": 1e-3, "batch_size": 2, "output": output,
                  "params": {"checkpoint_every": 2, **params}},
    }
    path = root / name
    path.write_text(yaml.safe_dump(manifest))
    return path


def error_lines(err):
    """stderr without transformers' weight-loading progress bar."""
    return [line for line in err.replace("\r", "\n").splitlines()
            if line.strip() and not line.startswith("Loading weights")]


def adapter_weights(folder):
    return {**load_file(str(folder / "lora.safetensors")), **load_file(str(folder / "modules.safetensors"))}


def test_reader_videos_match_lerobots_own_decoding(task):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from anchordream_lerobot.reader import LeRobotReader

    reader = LeRobotReader(cameras={"top": "observation.images.top"})
    lengths = [len(t) for t in reader.read(task / "seed")]
    videos = reader.read_videos(task / "seed", [1])
    assert len(videos) == 1 and videos[0]["top"].shape == (lengths[1], 32, 32, 3)
    ds = LeRobotDataset("local/seed", root=task / "seed", video_backend="pyav")
    for frame in (0, 7, lengths[1] - 1):
        theirs = ds[lengths[0] + frame]["observation.images.top"].numpy().transpose(1, 2, 0)
        assert np.array_equal(np.rint(theirs * 255).astype(np.uint8), videos[0]["top"][frame])


def test_training_data_pairs_real_views_with_renders_at_their_size(task):
    from anchordream.config import load_manifest
    from anchordream.stages import RunContext
    from anchordream_cosmos.training import build_trainer

    from anchordream.stages.training_data import training_pairs

    run = RunContext.from_manifest(load_manifest(write_manifest(task, output="data")))
    episodes = training_pairs(run)
    assert [e.id for e in episodes] == ["episode_000000", "episode_000001"]
    for ep in episodes:
        # the camera is configured at 64x64 but the video is 32x32: rendered at the video's size
        assert ep.real.shape == ep.render.shape and ep.real.shape[1:] == (32, 32, 3)
        assert ep.features.shape == (len(ep.real), 8)
        assert ep.render.any() and ep.real.std() > 0   # the robot is in view; the video is not blank
    trainer = build_trainer(run)
    assert [(e.id, e.length) for e in trainer.episodes] == [(e.id, len(e.real)) for e in episodes]
    batch = trainer.sample_batch(0)
    # latents of 9 frames at 32x32: 3 latent frames of 4x4 (the tiny VAE's 8x spatial compression)
    assert batch.x0.shape == batch.anchor.shape == (2, 16, 3, 4, 4) and batch.frame_size == (32, 32)
    assert batch.trajectory.shape == (2, 16, 9)
    assert not (task / "data" / "checkpoints").exists()   # nothing written before training


def test_loss_is_finite_and_falls_on_one_fixed_batch(task):
    from anchordream.config import load_manifest
    from anchordream.stages import RunContext
    from anchordream_cosmos.training import build_trainer

    trainer = build_trainer(RunContext.from_manifest(load_manifest(write_manifest(task, output="overfit"))))
    trained = {n: p.detach().clone() for n, p in zip(trainer.names, trainer.trainable)}
    assert any("lora_A" in n for n in trained) and any(n.startswith("patch_embed.") for n in trained)
    assert any(n.startswith("trajectory_embedder.") for n in trained)
    assert not any("transformer_blocks.0.attn1.to_q.base_layer" in n for n in trained)  # frozen
    batch = trainer.sample_batch(0)
    losses = [trainer.train_step(batch) for _ in range(20)]
    assert all(math.isfinite(v) for v in losses)
    assert np.mean(losses[-5:]) < 0.9 * np.mean(losses[:5]), losses


def test_train_command_writes_an_adapter_that_changes_generation(task, capsys):
    from anchordream_cosmos.backbone import CosmosBackbone

    assert main(["train", str(write_manifest(task, output="run_a"))]) == 0
    out = task / "run_a"
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["step-000002", "step-000004"]
    log = json.loads((out / "loss.json").read_text())
    assert log["steps"] == [1, 2, 3, 4] and all(math.isfinite(v) for v in log["loss"])
    assert (out / "loss.png").read_bytes()[:4] == b"\x89PNG"
    assert "trained 4/4 steps" in capsys.readouterr().out

    def generate(**kw):
        backbone = CosmosBackbone(model=task / "model", device="cpu", trajectory_length=16,
                                  safety_checker="none", **kw)
        render = np.random.default_rng(0).integers(0, 256, (WINDOW, 32, 32, 3), dtype=np.uint8)
        return backbone.generate(render, "pick up the cube", None, GenerationSettings(steps=2, guidance=1.0,
                                                                                     window=WINDOW)).frames

    assert not np.array_equal(generate(lora=[out / "adapter"]), generate())


def test_same_seed_same_adapter_and_resume_continues(task):
    assert main(["train", str(write_manifest(task, output="full"))]) == 0
    assert main(["train", str(write_manifest(task, output="again"))]) == 0
    full, again = adapter_weights(task / "full" / "adapter"), adapter_weights(task / "again" / "adapter")
    assert full.keys() == again.keys() and all(np.array_equal(full[k], again[k]) for k in full)

    assert main(["train", str(write_manifest(task, output="halves", steps=2))]) == 0
    assert main(["train", str(write_manifest(task, output="halves", steps=4))]) == 0
    log = json.loads((task / "halves" / "loss.json").read_text())
    assert log["steps"] == [1, 2, 3, 4]
    assert log["loss"] == json.loads((task / "full" / "loss.json").read_text())["loss"]
    halves = adapter_weights(task / "halves" / "adapter")
    assert all(np.array_equal(full[k], halves[k]) for k in full)

    other = adapter_weights(_train_other_seed(task))
    assert not all(np.array_equal(full[k], other[k]) for k in full)


def _train_other_seed(task):
    assert main(["train", str(write_manifest(task, output="seed1", seed=1))]) == 0
    return task / "seed1" / "adapter"


def test_resume_with_other_settings_is_refused(task, capsys):
    assert main(["train", str(write_manifest(task, output="changed", steps=2))]) == 0
    capsys.readouterr()
    assert main(["train", str(write_manifest(task, output="changed", steps=4, max_grad_norm=0.5))]) == 2
    err = capsys.readouterr().err
    assert error_lines(err) == [err.strip().splitlines()[-1]]
    assert "other settings (params)" in err and "--restart" in err
    assert main(["train", "--restart", str(write_manifest(task, output="changed", steps=2, max_grad_norm=0.5))]) == 0


@pytest.mark.parametrize("case, message", [
    ("unmapped", "camera 'top' is not mapped to a video feature"),
    ("no_model", "file or folder not found"),
    ("bad_param", "train.params.checkpoint_evry"),
])
def test_bad_input_is_one_line_and_writes_nothing(task, capsys, case, message):
    # the seed's only video is mapped to another camera name (an empty map would map every
    # observation.images.<camera> feature to its own name)
    kwargs = {"unmapped": dict(cameras={"front": "observation.images.top"}), "no_model": dict(model="missing_model"),
              "bad_param": dict(checkpoint_evry=3)}[case]
    path = write_manifest(task, f"{case}.yaml", output=f"bad_{case}", **kwargs)
    assert main(["train", str(path)]) == 2
    err = capsys.readouterr().err
    assert len(error_lines(err)) == 1 and message in err, err
    assert not (task / f"bad_{case}").exists()
