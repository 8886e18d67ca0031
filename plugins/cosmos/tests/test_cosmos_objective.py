"""The training objective against Cosmos-Predict2's published Video2World training config.

The expected values are the published ones and their closed forms, not our code's output:
log(sigma) ~ N(0, 1) (EDMSDE p_mean=0, p_std=1), times sqrt(state_t) with adjust_video_noise,
the EDM x0 weight (sigma^2 + sigma_data^2) / (sigma sigma_data)^2 (AnchorDream) or
(1 + sigma)^2 / sigma^2 (cosmos-predict2 now), loss_scale 10, text dropout 0.2, and
0, 1 or 2 conditioning latent frames drawn uniformly (min_num_conditional_frames=0,
max_num_conditional_frames=2, torch.randint).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from anchordream_cosmos.train_params import TrainParams
from anchordream_cosmos.training.window_latents import window_starts

from .conftest import train_manifest

DRAWS = 20000


def draw(latent_frames, **params):
    from anchordream_cosmos.training.objective import sample_sigma

    return sample_sigma(TrainParams(**params), latent_frames, DRAWS, torch.Generator().manual_seed(0))


def test_log_sigma_is_standard_normal_without_the_video_adjustment():
    log_sigma = draw(48, adjust_video_noise=False).log()
    assert abs(log_sigma.median()) < 0.03 and abs(log_sigma.std() - 1) < 0.02


@pytest.mark.parametrize("latent_frames", [24, 48])
def test_video_adjustment_scales_sigma_by_sqrt_latent_frames(latent_frames):
    log_sigma = draw(latent_frames).log()
    assert abs(log_sigma.median() - 0.5 * math.log(latent_frames)) < 0.03
    assert abs(log_sigma.std() - 1) < 0.02          # a shift of log(sigma): the spread stays


def test_median_t_for_a_189_frame_window_is_cosmos():
    sigma = draw(48)
    assert abs((sigma / (1 + sigma)).median() - 0.874) < 0.005   # sqrt(48) / (1 + sqrt(48))


def test_high_sigma_share_is_log_uniform_from_200_to_100000():
    sigma = draw(48, high_sigma_ratio=0.05)
    high = sigma[sigma >= 200]
    # the log-normal part reaches 200 with probability P(z > log(200 / sqrt(48))) ~ 4e-4
    assert abs(len(high) / DRAWS - 0.05) < 0.006
    assert high.max() <= 100000
    fractions = ((high.log() - math.log(200)) / math.log(500)).numpy()
    assert abs(np.median(fractions) - 0.5) < 0.05


@pytest.mark.parametrize("sigma", [0.01, 0.3, 1.0, 6.93, 80.0, 5000.0])
def test_velocity_weight_is_cosmos_x0_weight_times_t_squared(sigma):
    from anchordream_cosmos.training.objective import velocity_weight

    s = torch.tensor([sigma], dtype=torch.float64)
    t = sigma / (1 + sigma)
    edm = (sigma ** 2 + 1) / sigma ** 2                # sigma_data = 1
    assert velocity_weight(s, "edm").item() == pytest.approx(edm * t ** 2, rel=1e-12)
    assert velocity_weight(s, "edm").item() == pytest.approx(t ** 2 + (1 - t) ** 2, rel=1e-12)
    assert velocity_weight(s, "uniform").item() == pytest.approx((1 + sigma) ** 2 / sigma ** 2 * t ** 2, rel=1e-12)
    edm_half = (sigma ** 2 + 0.25) / (sigma * 0.5) ** 2
    assert velocity_weight(s, "edm", sigma_data=0.5).item() == pytest.approx(edm_half * t ** 2, rel=1e-12)


@pytest.mark.parametrize("weighting", ["edm", "uniform"])
def test_loss_equals_cosmos_x0_loss_with_its_preconditioning(weighting):
    """Cosmos: x_t = x0 + sigma eps, D = c_skip x_t + c_out F (RectifiedFlowScaling), the first
    frames replaced by x0, loss = 10 * mean(w(sigma) (D - x0)^2) over every element."""
    from anchordream_cosmos.training.objective import denoising_loss

    g = torch.Generator().manual_seed(1)
    x0, eps, velocity = (torch.randn(3, 4, 5, 2, 2, generator=g, dtype=torch.float64) for _ in range(3))
    sigma = torch.tensor([0.05, 1.0, 40.0], dtype=torch.float64)
    indicator = torch.zeros(3, 1, 5, 1, 1, dtype=torch.float64)
    indicator[1, :, :1] = 1
    indicator[2, :, :2] = 1

    s = sigma.view(-1, 1, 1, 1, 1)
    t = s / (1 + s)
    denoised = (1 - t) * (x0 + s * eps) - t * velocity
    denoised = indicator * x0 + (1 - indicator) * denoised
    w = (s ** 2 + 1) / s ** 2 if weighting == "edm" else (1 + s) ** 2 / s ** 2
    theirs = 10 * (w * (denoised - x0) ** 2).mean()

    ours = denoising_loss(velocity, x0, eps, sigma, indicator, TrainParams(loss_weighting=weighting))
    assert ours.item() == pytest.approx(theirs.item(), rel=1e-10)


# -- the batches: dropout and conditioning frequencies --------------------------------


@pytest.fixture(scope="module")
def trainer_for(train_folder):
    """A trainer on the tiny model with given train params (the model and seeds built once);
    windows start every 4th frame, which keeps the latent cache small."""
    from anchordream_cosmos.training import build_trainer

    from anchordream.config import load_manifest
    from anchordream.stages import RunContext

    def make(name, **params):
        path = train_manifest(train_folder, name, steps=1, **{"window_stride": 4, **params})
        return build_trainer(RunContext.from_manifest(load_manifest(path)))
    return make


def batches(trainer, count):
    return [trainer.sample_batch(step) for step in range(count)]


def test_a_fifth_of_prompts_are_the_empty_prompts_embedding(trainer_for):
    trainer = trainer_for("text")
    empty = trainer.backbone.encode_text("").float()
    prompt = trainer.embeds[trainer.episodes[0].prompt]
    assert not torch.equal(empty, prompt)
    samples = [e for b in batches(trainer, 5000) for e in b.prompt_embeds]
    dropped = sum(torch.equal(e, empty[0]) for e in samples)
    kept = sum(torch.equal(e, prompt[0]) for e in samples)
    assert dropped + kept == len(samples)
    assert abs(dropped / len(samples) - 0.2) < 0.015, dropped / len(samples)


def test_text_dropout_to_zeros_and_trajectory_dropout(trainer_for):
    trainer = trainer_for("zeros", text_dropout=0.5, text_dropout_to="zeros", trajectory_dropout=0.3)
    drawn = batches(trainer, 1000)
    zeros = [not e.any() for b in drawn for e in b.prompt_embeds]
    assert abs(np.mean(zeros) - 0.5) < 0.04
    masked = [not m.any() for b in drawn for m in b.trajectory_mask]
    assert abs(np.mean(masked) - 0.3) < 0.04
    assert all(not tr.any() for b in drawn for tr, m in zip(b.trajectory, b.trajectory_mask) if not m.any())
    assert all(m.any() for b in batches(trainer_for("kept"), 300) for m in b.trajectory_mask)   # default 0


def test_conditioning_is_0_1_or_2_latent_frames_uniformly(trainer_for):
    counts = np.bincount([k for b in batches(trainer_for("cond"), 3000) for k in b.condition_latent_frames])
    assert len(counts) == 3
    assert np.all(np.abs(counts / counts.sum() - 1 / 3) < 0.02), counts


def test_batch_sigmas_follow_the_window_adjustment(trainer_for):
    trainer = trainer_for("sigmas")
    sigma = torch.cat([b.sigma for b in batches(trainer, 2000)])
    latent_frames = 3                                      # the tests' 9-frame window
    assert abs(sigma.log().median() - 0.5 * math.log(latent_frames)) < 0.05
    assert torch.equal(trainer.sample_batch(7).sigma, trainer.sample_batch(7).sigma)   # (seed, step) only


def test_conditioning_that_leaves_nothing_to_denoise_is_refused(trainer_for):
    from anchordream.errors import AnchorDreamError

    with pytest.raises(AnchorDreamError, match="max_condition_latent_frames 3 leaves nothing to denoise"):
        trainer_for("too_many", max_condition_latent_frames=3)


def test_a_conditioning_range_upside_down_is_refused():
    with pytest.raises(ValueError, match="min_condition_latent_frames 2 is above max_condition_latent_frames 1"):
        TrainParams(min_condition_latent_frames=2, max_condition_latent_frames=1)


def test_first_window_share_draws_the_generations_first_window(trainer_for):
    """A share of samples is the generation's first window: start 0, no conditioning frame;
    the rest keep Cosmos' uniform starts and counts, and a share of 0 leaves the batches
    exactly as before the option (no extra draw)."""
    plain, shared = trainer_for("plain"), trainer_for("first", first_window_share=0.4)
    drawn = [(start, k) for b in batches(shared, 1500) for start, k in zip(b.starts, b.condition_latent_frames)]
    first = np.mean([start == 0 and k == 0 for start, k in drawn])
    starts = {len(window_starts(ep.length, shared.settings.window, 4)) for ep in shared.episodes}
    uniform = np.mean([1 / (n * 3) for n in starts])       # the chance of (0, 0) without the option
    assert abs(first - (0.4 + 0.6 * uniform)) < 0.04, (first, uniform)
    assert {k for _, k in drawn} == {0, 1, 2} and len({start for start, _ in drawn}) > 1
    zero = trainer_for("zero", first_window_share=0.0)
    for step in (0, 5):
        a, b = plain.sample_batch(step), zero.sample_batch(step)
        assert a.starts == b.starts and a.condition_latent_frames == b.condition_latent_frames
        assert torch.equal(a.noise, b.noise) and torch.equal(a.sigma, b.sigma)


def test_token_reliance_is_zero_for_a_model_that_ignores_its_tokens_and_not_for_one_that_reads_them(trainer_for):
    """A zero embedder (what a model never trained on tokens has) gives another episode's tokens
    exactly its own loss; an embedder that turns trajectories into distinct tokens changes it on
    every batch, even where a batch holds one episode twice; the trainer's own params are put back."""
    from anchordream_cosmos.training.token_reliance import token_reliance

    trainer = trainer_for("reliance", text_dropout=0.3)
    embedder = trainer.transformer.trajectory_embedder
    assert not embedder.proj.weight.any()
    ignored = token_reliance(trainer, 3)
    assert ignored["own"] == ignored["other"] and ignored["difference"] == 0 and ignored["worse"] == 0
    assert trainer.settings.params.first_window_share == 0 and trainer.settings.params.text_dropout == 0.3
    with torch.no_grad():
        embedder.proj.weight.copy_(torch.randn(embedder.proj.weight.shape, generator=torch.Generator().manual_seed(0)))
    read = token_reliance(trainer, 3)
    assert all(a != b for a, b in zip(read["own"], read["other"])), read
    assert read["low"] <= read["difference"] <= read["high"]
