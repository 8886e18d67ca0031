"""``train.params.object_weight``: the latent positions that show an object, found on frames
whose objects are known, and the loss they weigh into."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from anchordream.errors import AnchorDreamError
from anchordream.stages.training_data import TrainingEpisode

from .test_scratch import TINY, trainer_for

SIZE, FRAMES = 32, 10
TABLE, CUBE, ROBOT = (150, 120, 90), (200, 30, 30), (230, 230, 235)


def scene_episode(index: int, cube_xy: tuple[int, int], *, mask: bool = True) -> TrainingEpisode:
    """A shaded table, a 4x4 cube at ``cube_xy`` (pixels) and a robot block sweeping left to
    right along the top rows, which the render's mask covers."""
    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    table = np.array(TABLE, float) * (0.9 + 0.1 * (xx / SIZE))[..., None]
    real = np.repeat(table[None], FRAMES, axis=0)
    x, y = cube_xy
    real[:, y:y + 4, x:x + 4] = CUBE
    robot = np.zeros((FRAMES, SIZE, SIZE), bool)
    for t in range(FRAMES):
        robot[t, 0:8, 2 * t:2 * t + 8] = True
    real[robot] = ROBOT
    render = np.zeros_like(real)
    render[robot] = ROBOT
    features = np.zeros((FRAMES, 8), np.float32)
    return TrainingEpisode(f"episode_{index}", real.astype(np.uint8), render.astype(np.uint8), features,
                           "pick up the cube", 5.0, robot if mask else None)


CUBES = [(4, 16), (12, 20), (20, 16), (24, 24), (8, 24)]


@pytest.fixture
def episodes():
    return [scene_episode(i, xy) for i, xy in enumerate(CUBES)]


@pytest.fixture
def model(tmp_path, episodes):
    from anchordream_cosmos.patch_autoencoder import fit_patch_autoencoder
    from anchordream_cosmos.scratch import build_scratch_model

    autoencoder = fit_patch_autoencoder([f for e in episodes for f in (e.real, e.render)])
    return build_scratch_model(tmp_path / "model", autoencoder, **TINY)


def test_the_masks_mark_the_cube_and_neither_the_table_nor_the_robot(tmp_path, model, episodes):
    trainer = trainer_for(model, tmp_path / "out", episodes, 1, window=8, object_weight=9.0)
    objects = trainer.objects
    # the median of five demos whose cubes stand apart is the empty table (and the robot's sweep)
    table = np.array(TABLE) * (0.9 + 0.1 * (np.arange(SIZE) / SIZE))[:, None]
    np.testing.assert_allclose(objects.background[20, :, :], table, atol=1)
    for episode, (x, y), masks in zip(episodes, CUBES, objects.masks):
        expected = np.zeros((SIZE // 4, SIZE // 4), bool)
        expected[y // 4:(y + 3) // 4 + 1, x // 4:(x + 3) // 4 + 1] = True
        assert masks.shape == (FRAMES, SIZE // 4, SIZE // 4)
        assert all(np.array_equal(m, expected) for m in masks), episode.id
    window = objects.window(0, 6, 8)   # 4 frames left: padded with the last
    assert window.shape == (1, 1, 8, SIZE // 4, SIZE // 4) and bool((window == window[:, :, :1]).all())

    batch = trainer.sample_batch(0)
    assert batch.objects.shape == (2, 1, 8, SIZE // 4, SIZE // 4) and set(batch.objects.unique().tolist()) == {0, 1}
    trainer.run()
    assert np.isfinite(trainer.losses).all()


def test_the_objects_weigh_one_plus_the_weight_in_the_loss():
    from anchordream_cosmos.train_params import TrainParams
    from anchordream_cosmos.training.objective import denoising_loss

    gen = torch.Generator().manual_seed(0)
    velocity, x0, noise = (torch.randn(2, 4, 3, 2, 2, generator=gen) for _ in range(3))
    sigma = torch.tensor([0.5, 2.0], dtype=torch.float64)
    indicator = torch.zeros(2, 1, 3, 1, 1)
    indicator[1, :, :1] = 1
    objects = torch.zeros(2, 1, 3, 2, 2)
    objects[0, 0, 1, 1, 0] = objects[1, 0, 2, 0, 1] = 1
    params = TrainParams(object_weight=4.0)
    lam = (sigma ** 2 + 1) / (1 + sigma) ** 2
    error = (velocity - (noise - x0)) ** 2 * (1 - indicator)
    expected = 10 * (lam.float().view(-1, 1, 1, 1, 1) * error * (1 + 4 * objects)).mean()
    torch.testing.assert_close(denoising_loss(velocity, x0, noise, sigma, indicator, params, objects=objects), expected)
    plain = denoising_loss(velocity, x0, noise, sigma, indicator, params)
    assert float(denoising_loss(velocity, x0, noise, sigma, indicator, params, objects=objects)) > float(plain)


def test_without_robot_masks_it_says_what_to_do_and_off_it_changes_no_checkpoint(tmp_path, model, episodes):
    from anchordream_cosmos.train_params import TrainParams
    from anchordream_cosmos.training import TrainSettings

    unmasked = [scene_episode(i, xy, mask=False) for i, xy in enumerate(CUBES)]
    with pytest.raises(AnchorDreamError, match="no robot mask.*object_weight 0"):
        trainer_for(model, tmp_path / "out", unmasked, 1, window=8, object_weight=1.0)
    off = trainer_for(model, tmp_path / "off", episodes, 1, window=8)
    assert off.objects is None and off.sample_batch(0).objects is None
    # checkpoints written before the option resume: off, it is not among the settings they keep
    settings = TrainSettings(steps=1, learning_rate=1e-3, batch_size=2, lora_rank=16, lora_alpha=16, window=8,
                             condition_frames=1, params=TrainParams(mode="full"))
    assert "object_weight" not in settings.resumable_fields()["params"]
    on = TrainSettings(**{**settings.__dict__, "params": TrainParams(mode="full", object_weight=2.0)})
    assert on.resumable_fields()["params"]["object_weight"] == 2.0


def test_token_reliance_also_measures_the_objects_positions_alone(tmp_path, model):
    """Its error on the objects' positions is what the loss's object weight multiplies: the loss
    is linear in the weight, with the slope that error times the objects' share of positions."""
    from anchordream_cosmos.training.objective import denoising_loss, predicted_velocity
    from anchordream_cosmos.training.token_reliance import FIRST_STEP, token_reliance

    episodes = [scene_episode(i, xy) for i, xy in enumerate(CUBES)]
    for i, episode in enumerate(episodes):
        episode.features[:] = i / len(episodes)   # trajectories told apart by their features
    trainer = trainer_for(model, tmp_path / "out", episodes, 1, window=8, object_weight=9.0)
    embedder = trainer.transformer.trajectory_embedder
    with torch.no_grad():
        embedder.proj.weight.copy_(torch.randn(embedder.proj.weight.shape, generator=torch.Generator().manual_seed(0)))
    figures = token_reliance(trainer, 2)
    cube = figures["objects"]
    assert all(a != b for a, b in zip(cube["own"], cube["other"])) and cube["low"] <= cube["difference"] <= cube["high"]

    trained = trainer.settings.params
    trainer.settings.params = first = trained.model_copy(update={"first_window_share": 1.0, "text_dropout": 0.0,
                                                                  "trajectory_dropout": 0.0})
    batch = trainer.sample_batch(FIRST_STEP)
    with torch.no_grad():
        predicted = predicted_velocity(trainer, batch)
    trainer.settings.params = trained
    light, heavy = (float(denoising_loss(*predicted, first.model_copy(update={"object_weight": w}),
                                         trainer.pipe.sigma_data, batch.objects)) for w in (0.0, 9.0))
    share = float((batch.objects * (1 - predicted[4])).expand_as(predicted[0]).mean())
    assert figures["own"][0] == pytest.approx(heavy, rel=1e-5)
    assert cube["own"][0] == pytest.approx((heavy - light) / 9.0 / share, rel=1e-4)
