"""The trainer's data: episodes read one at a time into the latent cache, and resized as generation resizes.

Three scripted PiPER demos recorded at 40x40, a size the tiny model (16-pixel patches) cannot
take: the trainer must train at the size generation uses (48x48), not refuse it; and building
the cache must never hold two episodes' pixels at once.
"""

from __future__ import annotations

import weakref

import numpy as np
import pytest
import torch

from .conftest import TRAIN_WINDOW, make_train_folder, train_manifest

SIZE = 40   # no multiple of 16


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    return make_train_folder(tmp_path_factory.mktemp("data"), episodes=3, size=SIZE)


def run_for(root, output, **params):
    from anchordream.config import load_manifest
    from anchordream.stages import RunContext

    path = train_manifest(root, output, steps=2, size=SIZE, checkpoint_every=100, window_stride=4, **params)
    return RunContext.from_manifest(load_manifest(path))


def test_the_cache_is_built_one_episode_at_a_time(task, monkeypatch):
    """Every array of pixels an episode's reading makes (decoded views, tiled frames, render) is
    tracked; when the next episode is read, none of an earlier episode's may still be alive."""
    from anchordream.stages import training_data
    from anchordream_cosmos.training import build_trainer
    from anchordream_lerobot.reader import LeRobotReader

    alive_at_read: list[int] = []
    tracked: list[weakref.ref] = []
    original_pair, original_videos = training_data.TrainingPairs._pair, LeRobotReader.read_videos

    def pair(self, index, renderer):
        alive_at_read.append(sum(ref() is not None for ref in tracked))
        episode = original_pair(self, index, renderer)
        tracked.extend(weakref.ref(a) for a in (episode.real, episode.render))
        return episode

    def read_videos(self, *args, **kwargs):
        videos = original_videos(self, *args, **kwargs)
        tracked.extend(weakref.ref(frames) for views in videos for frames in views.values())
        return videos

    monkeypatch.setattr(training_data.TrainingPairs, "_pair", pair)
    monkeypatch.setattr(LeRobotReader, "read_videos", read_videos)
    trainer = build_trainer(run_for(task, "streamed"))
    assert alive_at_read == [0, 0, 0]   # three episodes read, each with no other's pixels in memory
    assert len(tracked) >= 6 and all(ref() is None for ref in tracked)   # and none kept for training
    assert len(trainer.windows.paths) == 3 and len(trainer.episodes) == 3
    trainer.train_step(trainer.sample_batch(0))


def test_frames_the_model_cannot_take_are_trained_at_generations_size(task, monkeypatch):
    from anchordream.generation import GenerationSettings, pad_frames
    from anchordream.stages.training_data import training_pairs
    from anchordream_cosmos.backbone import _resized
    from anchordream_cosmos.pipeline import AnchoredVideo2WorldPipeline
    from anchordream_cosmos.training import build_trainer

    run = run_for(task, "resized")
    trainer = build_trainer(run)
    batch = trainer.sample_batch(0)
    # 40x40 -> 48x48: latents of 6x6 (the tiny VAE's 8x), the padding mask at the model's size
    assert batch.frame_size == (48, 48) and batch.x0.shape[-2:] == batch.anchor.shape[-2:] == (6, 6)

    # what generation feeds the model for a 40x40 render is 48x48 too, resized the same way
    seen = []
    denoise = AnchoredVideo2WorldPipeline.denoise_window
    monkeypatch.setattr(AnchoredVideo2WorldPipeline, "denoise_window",
                        lambda self, render, *a, **k: seen.append(render.shape[-2:]) or denoise(self, render, *a, **k))
    backbone = trainer.backbone
    from anchordream_cosmos.backbone import CosmosBackbone

    generator = CosmosBackbone(None, model=task / "model", device="cpu", trajectory_length=16, safety_checker="none")
    frames = np.random.default_rng(0).integers(0, 256, (TRAIN_WINDOW, SIZE, SIZE, 3), dtype=np.uint8)
    generator.generate(frames, "pick up the cube", None, GenerationSettings(steps=1, guidance=1.0, window=TRAIN_WINDOW))
    assert seen == [torch.Size(batch.frame_size)]

    # each cached row is the VAE latent of the window of the episode's frames at that size
    first = next(iter(training_pairs(run)))
    with torch.no_grad():
        for frames, name in ((first.real, "real"), (first.render, "render")):
            video = backbone._to_video(pad_frames(_resized(frames, (48, 48))[4:], TRAIN_WINDOW))
            expected = backbone.pipe.encode_render(video)
            cached = trainer.windows.latents(0, 4)[0 if name == "real" else 1]
            torch.testing.assert_close(cached, expected, rtol=1e-5, atol=1e-6)
    assert trainer.train_step(batch) > 0
