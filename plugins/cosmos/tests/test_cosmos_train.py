"""`anchordream train`: LoRA fine-tuning on (real video, render) pairs of real seed demos.

Two scripted PiPER demos with a real top-camera video, a tiny random Cosmos model (stock
transformer, expanded at load), MuJoCo renders of the same trajectories.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from anchordream.generation import GenerationSettings
from anchordream.cli import main

from .conftest import TRAIN_WINDOW, adapter_weights, train_manifest


def write_manifest(root, name=None, *, output="train", steps=4, cameras=None, model="model", **params):
    """The camera at 64 px, twice the seed video's size; windows start every 4th frame, which
    keeps the latent cache each run builds small."""
    return train_manifest(root, output, name=name or "m.yaml", steps=steps, size=64, model=model, cameras=cameras,
                          **{"window_stride": 4, **params})


def error_lines(err):
    """stderr without transformers' weight-loading progress bar."""
    return [line for line in err.replace("\r", "\n").splitlines()
            if line.strip() and not line.startswith("Loading weights")]


def test_reader_videos_match_lerobots_own_decoding(train_folder):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from anchordream_lerobot.reader import LeRobotReader

    reader = LeRobotReader(cameras={"top": "observation.images.top"})
    lengths = [len(t) for t in reader.read(train_folder / "seed")]
    videos = reader.read_videos(train_folder / "seed", [1])
    assert len(videos) == 1 and videos[0]["top"].shape == (lengths[1], 32, 32, 3)
    ds = LeRobotDataset("local/seed", root=train_folder / "seed", video_backend="pyav")
    for frame in (0, 7, lengths[1] - 1):
        theirs = ds[lengths[0] + frame]["observation.images.top"].numpy().transpose(1, 2, 0)
        assert np.array_equal(np.rint(theirs * 255).astype(np.uint8), videos[0]["top"][frame])


def test_training_data_pairs_real_views_with_renders_at_their_size(train_folder):
    from anchordream.config import load_manifest
    from anchordream.stages import RunContext
    from anchordream_cosmos.training import build_trainer

    from anchordream.stages.training_data import training_pairs

    run = RunContext.from_manifest(load_manifest(write_manifest(train_folder, output="data")))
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
    assert not (train_folder / "data" / "checkpoints").exists()   # nothing written before training


def test_loss_is_finite_and_falls_on_one_fixed_batch(train_folder):
    from anchordream.config import load_manifest
    from anchordream.stages import RunContext
    from anchordream_cosmos.training import build_trainer

    trainer = build_trainer(RunContext.from_manifest(load_manifest(write_manifest(train_folder, output="overfit"))))
    trained = {n: p.detach().clone() for n, p in zip(trainer.names, trainer.trainable)}
    assert any("lora_A" in n for n in trained) and any(n.startswith("patch_embed.") for n in trained)
    assert any(n.startswith("trajectory_embedder.") for n in trained)
    assert not any("transformer_blocks.0.attn1.to_q.base_layer" in n for n in trained)  # frozen
    batch = trainer.sample_batch(0)
    losses = [trainer.train_step(batch) for _ in range(20)]
    assert all(math.isfinite(v) for v in losses)
    assert np.mean(losses[-5:]) < 0.9 * np.mean(losses[:5]), losses


def test_train_command_writes_an_adapter_that_changes_generation(train_folder, capsys):
    from anchordream_cosmos.backbone import CosmosBackbone

    assert main(["train", str(write_manifest(train_folder, output="run_a"))]) == 0
    out = train_folder / "run_a"
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["step-000002", "step-000004"]
    log = json.loads((out / "loss.json").read_text())
    assert log["steps"] == [1, 2, 3, 4] and all(math.isfinite(v) for v in log["loss"])
    assert (out / "loss.png").read_bytes()[:4] == b"\x89PNG"
    assert "trained 4/4 steps" in capsys.readouterr().out

    def generate(**kw):
        backbone = CosmosBackbone(model=train_folder / "model", device="cpu", trajectory_length=16,
                                  safety_checker="none", **kw)
        render = np.random.default_rng(0).integers(0, 256, (TRAIN_WINDOW, 32, 32, 3), dtype=np.uint8)
        return backbone.generate(render, "pick up the cube", None, GenerationSettings(steps=2, guidance=1.0,
                                                                                     window=TRAIN_WINDOW)).frames

    assert not np.array_equal(generate(lora=[out / "adapter"]), generate())


def test_same_seed_same_adapter_and_resume_continues(train_folder):
    assert main(["train", str(write_manifest(train_folder, output="full"))]) == 0
    assert main(["train", str(write_manifest(train_folder, output="again"))]) == 0
    full, again = adapter_weights(train_folder / "full" / "adapter"), adapter_weights(train_folder / "again" / "adapter")
    assert full.keys() == again.keys() and all(np.array_equal(full[k], again[k]) for k in full)

    assert main(["train", str(write_manifest(train_folder, output="halves", steps=2))]) == 0
    assert main(["train", str(write_manifest(train_folder, output="halves", steps=4))]) == 0
    log = json.loads((train_folder / "halves" / "loss.json").read_text())
    assert log["steps"] == [1, 2, 3, 4]
    assert log["loss"] == json.loads((train_folder / "full" / "loss.json").read_text())["loss"]
    halves = adapter_weights(train_folder / "halves" / "adapter")
    assert all(np.array_equal(full[k], halves[k]) for k in full)

    other = adapter_weights(_train_other_seed(train_folder))
    assert not all(np.array_equal(full[k], other[k]) for k in full)


def _train_other_seed(train_folder):
    assert main(["train", str(write_manifest(train_folder, output="seed1", seed=1))]) == 0
    return train_folder / "seed1" / "adapter"


def test_resume_with_other_settings_is_refused(train_folder, capsys):
    assert main(["train", str(write_manifest(train_folder, output="changed", steps=2))]) == 0
    capsys.readouterr()
    assert main(["train", str(write_manifest(train_folder, output="changed", steps=4, max_grad_norm=0.5))]) == 2
    err = capsys.readouterr().err
    assert error_lines(err) == [err.strip().splitlines()[-1]]
    assert "other settings (params)" in err and "--restart" in err
    assert main(["train", "--restart", str(write_manifest(train_folder, output="changed", steps=2, max_grad_norm=0.5))]) == 0


@pytest.mark.parametrize("case, message", [
    ("unmapped", "camera 'top' is not mapped to a video feature"),
    ("no_model", "file or folder not found"),
    ("bad_param", "train.params.checkpoint_evry"),
])
def test_bad_input_is_one_line_and_writes_nothing(train_folder, capsys, case, message):
    # the seed's only video is mapped to another camera name (an empty map would map every
    # observation.images.<camera> feature to its own name)
    kwargs = {"unmapped": dict(cameras={"front": "observation.images.top"}), "no_model": dict(model="missing_model"),
              "bad_param": dict(checkpoint_evry=3)}[case]
    path = write_manifest(train_folder, f"{case}.yaml", output=f"bad_{case}", **kwargs)
    assert main(["train", str(path)]) == 2
    err = capsys.readouterr().err
    assert len(error_lines(err)) == 1 and message in err, err
    assert not (train_folder / f"bad_{case}").exists()
