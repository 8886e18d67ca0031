"""A model trained from scratch: the patch autoencoder, the folder ``anchordream-cosmos-init``
builds, full training (resumable) and generation from its result, and the two ablations.

The seed demos are the training tests' (two scripted PiPER demos, 32 px); their pairs are
rendered once per module, and the trainer is built on them directly where the command line
(which renders them again) adds nothing.
"""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
import torch
import yaml

from anchordream.cli import main
from anchordream.errors import AnchorDreamError
from anchordream.generation import GenerationSettings

from .conftest import TRAIN_WINDOW, make_trajectory, train_manifest

#: the tiny transformer of these tests
TINY = dict(layers=2, heads=2, head_dim=16, trajectory_length=16)
INIT_ARGS = ["--layers", "2", "--heads", "2", "--head-dim", "16", "--trajectory-length", "16"]


#: a tabletop scene's colours: table, cube, robot links
PALETTE = np.array([[150, 110, 70], [200, 30, 30], [220, 220, 225]], dtype=float)


def scene_frames(count: int, seed: int, size: int = 32) -> np.ndarray:
    """Frames like a tabletop camera's: smoothly lit table, a cube and a robot link at random
    places, sensor noise."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size] / size
    frames = []
    for _ in range(count):
        shade = 0.8 + 0.2 * np.sin(2 * xx + rng.uniform(0, 6)) * np.cos(yy + rng.uniform(0, 6))
        image = PALETTE[0] * shade[..., None]
        for colour, side in zip(PALETTE[1:], (6, 10)):
            x, y = rng.integers(0, size - side, 2)
            image[y:y + side, x:x + side // 2] = colour * shade[y:y + side, x:x + side // 2, None]
        frames.append(np.clip(image + rng.normal(0, 1, image.shape), 0, 255).astype(np.uint8))
    return np.stack(frames)


def test_patch_autoencoder_reconstructs_held_out_frames_with_normalised_latents(tmp_path):
    from anchordream_cosmos.model_folder import vae_scale_factors
    from anchordream_cosmos.patch_autoencoder import PatchAutoencoder, fit_patch_autoencoder, reconstruction_psnr
    from anchordream_cosmos.tiny import TINY_VAE
    from anchordream_cosmos.training.window_latents import vae_fingerprint

    fitted = scene_frames(16, seed=0)
    autoencoder = fit_patch_autoencoder(fitted, patch_size=4, z_dim=16)
    assert reconstruction_psnr(autoencoder, scene_frames(4, seed=1)) > 30   # held out

    video = torch.from_numpy(fitted).permute(3, 0, 1, 2)[None].float() / 127.5 - 1
    posterior = autoencoder.encode(video).latent_dist
    latents = posterior.mode()
    assert latents.shape == (1, 16, 16, 8, 8)   # one latent frame per frame
    assert torch.equal(posterior.sample(torch.Generator().manual_seed(0)), latents)
    mean = torch.tensor(autoencoder.config.latents_mean).view(1, -1, 1, 1, 1)
    std = torch.tensor(autoencoder.config.latents_std).view(1, -1, 1, 1, 1)
    normalised = (latents - mean) / std
    assert normalised.mean((0, 2, 3, 4)).abs().max() < 0.05
    # global scale (the default): one std for all, unit RMS overall, the components' own
    # proportions kept (the leading one, the patch brightness, the largest)
    spread = normalised.std((0, 2, 3, 4))
    assert len(set(autoencoder.config.latents_std)) == 1 and abs(float(normalised.pow(2).mean().sqrt()) - 1) < 0.05
    assert spread[0] == spread.max() and spread[0] > 2 * spread[-1]
    whitened = fit_patch_autoencoder(fitted, patch_size=4, z_dim=16, scale="channel")
    std = torch.tensor(whitened.config.latents_std).view(1, -1, 1, 1, 1)
    normalised = (whitened.encode(video).latent_dist.mode() - torch.tensor(whitened.config.latents_mean).view(1, -1, 1, 1, 1)) / std
    assert (normalised.std((0, 2, 3, 4)) - 1).abs().max() < 0.05
    (back,) = autoencoder.decode(latents, return_dict=False)
    assert back.shape == video.shape and back.abs().max() <= 1

    autoencoder.save_pretrained(tmp_path / "vae")
    assert {p.name for p in (tmp_path / "vae").iterdir()} == {"config.json", "diffusion_pytorch_model.safetensors"}
    again = PatchAutoencoder.from_pretrained(tmp_path / "vae", use_safetensors=True)
    assert all(torch.equal(a, b) for a, b in zip(again.state_dict().values(), autoencoder.state_dict().values()))
    assert vae_scale_factors(again.config) == (4, 1) and vae_scale_factors(TINY_VAE) == (8, 4)
    # the latent cache's key: the same for the same autoencoder wherever it was loaded from
    # (a trained model's folder carries a copy), another for another fit
    again.save_pretrained(tmp_path / "copied")
    assert vae_fingerprint(PatchAutoencoder.from_pretrained(tmp_path / "copied")) == vae_fingerprint(again)
    other = fit_patch_autoencoder(fitted, seed=1, max_patches=500)
    other.save_pretrained(tmp_path / "other")
    assert vae_fingerprint(PatchAutoencoder.from_pretrained(tmp_path / "vae")) == vae_fingerprint(again)
    assert vae_fingerprint(PatchAutoencoder.from_pretrained(tmp_path / "other")) != vae_fingerprint(again)


@pytest.fixture(scope="module")
def pairs(train_folder):
    """The seed demos' (real, render) pairs, read and rendered once."""
    from anchordream.config import load_manifest
    from anchordream.stages import RunContext
    from anchordream.stages.training_data import training_pairs

    return list(training_pairs(RunContext.from_manifest(load_manifest(train_manifest(train_folder, "pairs")))))


@pytest.fixture(scope="module")
def autoencoder(pairs):
    from anchordream_cosmos.patch_autoencoder import fit_patch_autoencoder

    return fit_patch_autoencoder([f for e in pairs for f in (e.real, e.render)])


def training_pairs_of(manifest, mode: str):
    from anchordream.config import load_manifest
    from anchordream.stages import RunContext
    from anchordream.stages.training_data import training_pairs

    return training_pairs(RunContext.from_manifest(load_manifest(manifest, check_files=False)), mode)


def trainer_for(model, output, episodes, steps: int, window: int = TRAIN_WINDOW, **params):
    """The full-mode trainer ``anchordream train`` builds, on episodes already read."""
    from anchordream_cosmos.backbone import CosmosBackbone
    from anchordream_cosmos.train_params import TrainParams
    from anchordream_cosmos.training import CosmosTrainer, TrainSettings

    backbone = CosmosBackbone(model=model, device="cpu", dtype="float32", safety_checker="none",
                              text_cache=output / "text_cache", max_sequence_length=32)
    settings = TrainSettings(steps=steps, learning_rate=1e-3, batch_size=2, lora_rank=16, lora_alpha=16,
                             window=window, condition_frames=1,
                             params=TrainParams(mode="full", checkpoint_every=2, **params))
    return CosmosTrainer(backbone, episodes, settings, output)


def test_init_then_train_full_then_generate_from_the_trained_folder(train_folder, capsys, arm):
    from anchordream_cosmos.backbone import CosmosBackbone
    from anchordream_cosmos.init_command import main as init
    from anchordream_cosmos.loading import load_pipeline
    from anchordream_cosmos.model_folder import ModelFolder
    from anchordream_cosmos.patch_autoencoder import PatchAutoencoder

    manifest = train_manifest(train_folder, "scratch_run", model="scratch", steps=2, mode="full")
    assert init([str(manifest), str(train_folder / "scratch"), *INIT_ARGS]) == 0
    printed = capsys.readouterr().out
    psnr = [float(v) for v in re.findall(r"([\d.]+) dB", printed)]
    # real frames (what it decodes: fitted to them), render frames (only conditioning, not fitted)
    assert len(psnr) == 2 and psnr[0] > 30 and psnr[1] > 20, printed
    geometry = ModelFolder.read(train_folder / "scratch").geometry
    assert (geometry.spatial, geometry.temporal, geometry.patch) == (4, 1, 2)
    pipe = load_pipeline(train_folder / "scratch")
    assert isinstance(pipe.vae, PatchAutoencoder) and pipe.vae_scale_factor_temporal == 1
    assert pipe.transformer.config.anchor_init == "random" and pipe.transformer.config.anchor_channels == 16
    # its tokens: continuous rotations, standardised by the seeds' own features
    from anchordream_cosmos.trajectory_embedder import standardisation

    assert pipe.transformer.trajectory_embedder.mode == "rotation_6d"
    seeds = [e.features for e in training_pairs_of(manifest, "rotation_6d").summaries]
    shift, scale = standardisation(seeds)
    np.testing.assert_allclose(pipe.transformer.trajectory_embedder.config.shift, shift)
    np.testing.assert_allclose(pipe.transformer.config.trajectory_feature_scale, scale)

    assert main(["train", str(manifest)]) == 0
    out = train_folder / "scratch_run"
    assert f"-> model {out / 'model'}" in capsys.readouterr().out
    assert not (out / "adapter").exists()

    def generate(model):
        backbone = CosmosBackbone(arm, model=model, device="cpu", safety_checker="none", max_sequence_length=32)
        render = np.random.default_rng(0).integers(0, 256, (TRAIN_WINDOW, 32, 32, 3), dtype=np.uint8)
        return backbone.generate(render, "pick up the cube", make_trajectory(TRAIN_WINDOW),
                                 GenerationSettings(steps=2, guidance=1.0, window=TRAIN_WINDOW)).frames

    # trained on the features its embedder takes, and saved with the same standardisation
    trained_config = json.loads((out / "model" / "transformer" / "config.json").read_text())
    assert trained_config["trajectory_feature_dim"] == 11
    np.testing.assert_allclose(trained_config["trajectory_feature_shift"], shift)
    trained = generate(out / "model")
    assert trained.shape == (TRAIN_WINDOW, 32, 32, 3) and trained.dtype == np.uint8
    # trained on plain renders, and says so: a run that renders with the key-state ghost is refused
    from anchordream_cosmos.params import CosmosParams

    assert trained_config["render_key_state_ghost"] == 0.0
    assert CosmosParams(model=out / "model", safety_checker="none").check_run((32, 32), TRAIN_WINDOW, {}) == []
    [problem] = CosmosParams(model=out / "model", safety_checker="none").check_run(
        (32, 32), TRAIN_WINDOW, {"key_state_ghost": 0.5})
    assert "trained on renders with render.params.key_state_ghost 0" in problem
    # trained on ghosted renders: the published model records them, and the manifest's run check holds it
    ghosted = train_manifest(train_folder, "ghost_run", model="scratch", steps=2, mode="full")
    data = yaml.safe_load(ghosted.read_text())
    data["render"]["params"] = {"key_state_ghost": 0.5}
    ghosted.write_text(yaml.safe_dump(data))
    assert main(["train", str(ghosted)]) == 0
    config = json.loads((train_folder / "ghost_run" / "model" / "transformer" / "config.json").read_text())
    assert config["render_key_state_ghost"] == 0.5
    from anchordream.config import check_run, load_manifest
    from anchordream.errors import ManifestErrors

    data["backbone"]["model"] = "ghost_run/model"
    del data["render"]["params"]
    ghosted.write_text(yaml.safe_dump(data))
    with pytest.raises(ManifestErrors, match="set render.params.key_state_ghost: 0.5"):
        check_run(load_manifest(ghosted), lambda: (32, 32))
    assert not np.array_equal(trained, generate(train_folder / "scratch"))

    capsys.readouterr()
    assert init([str(manifest), str(train_folder / "scratch"), *INIT_ARGS]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists" in err[0]
    # a summary is part of the trajectory conditioning: refused without it, before any work
    assert init([str(manifest), str(train_folder / "no_such"), *INIT_ARGS, "--no-trajectory",
                 "--trajectory-summary", "4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--trajectory-summary" in err[0] and not (train_folder / "no_such").exists()


@pytest.mark.parametrize("frames", ["real", "real+render"])
def test_init_fits_the_autoencoder_to_the_real_frames_unless_the_renders_are_asked_for(train_folder, capsys, frames):
    """What a generated video decodes through is fitted to what it decodes: the seeds' real frames
    (a render drawn with a ghost once took the components that keep the cube's colour);
    ``--autoencoder-frames real+render`` rebuilds the models fitted before."""
    from anchordream_cosmos.init_command import _subsample
    from anchordream_cosmos.init_command import main as init
    from anchordream_cosmos.patch_autoencoder import PatchAutoencoder, fit_patch_autoencoder

    manifest = train_manifest(train_folder, f"fit_{frames}", model="unused")
    out = train_folder / f"fitted_{frames.replace('+', '_')}"
    flags = [] if frames == "real" else ["--autoencoder-frames", frames]
    assert init([str(manifest), str(out), *INIT_ARGS, *flags]) == 0
    assert f"autoencoder, fitted to the {frames} frames:" in capsys.readouterr().out
    saved = PatchAutoencoder.from_pretrained(out / "vae")

    real, render = _subsample(training_pairs_of(manifest, "rotation_6d"), 2000)
    expected = fit_patch_autoencoder([real] if frames == "real" else [real, render])
    torch.testing.assert_close(saved.mean, expected.mean)
    torch.testing.assert_close(saved.basis, expected.basis)
    assert saved.config.latents_std == pytest.approx(expected.config.latents_std)
    other = fit_patch_autoencoder([real, render] if frames == "real" else [real])
    assert (saved.mean - other.mean).abs().max() > 0.01   # the renders are not the real frames


def test_full_training_resumed_matches_one_that_never_stopped(tmp_path, pairs, autoencoder):
    from safetensors.torch import load_file

    from anchordream_cosmos.loading import load_pipeline
    from anchordream_cosmos.scratch import build_scratch_model

    model = build_scratch_model(tmp_path / "model", autoencoder, **TINY)
    straight = trainer_for(model, tmp_path / "straight", pairs, 4, warmup_steps=3)
    assert straight.names == [n for n, _ in straight.transformer.named_parameters()]   # every weight, no LoRA
    assert [straight.learning_rate(s) for s in range(4)] == pytest.approx([1e-3 / 3, 2e-3 / 3, 1e-3, 1e-3])
    straight.run()
    trainer_for(model, tmp_path / "halves", pairs, 2, warmup_steps=3).run()
    resumed = trainer_for(model, tmp_path / "halves", pairs, 4, warmup_steps=3)
    assert resumed.step == 2
    resumed.run()

    logs = [json.loads((tmp_path / run / "loss.json").read_text()) for run in ("straight", "halves")]
    assert logs[0]["result"] == "model"
    np.testing.assert_allclose(logs[1]["loss"], logs[0]["loss"], rtol=1e-6)
    checkpoint = tmp_path / "halves" / "checkpoints" / "step-000004"
    assert sorted(p.name for p in checkpoint.iterdir()) == ["optimizer.safetensors", "state.json", "transformer"]
    weights = [load_file(str(tmp_path / run / "model" / "transformer" / "diffusion_pytorch_model.safetensors"))
               for run in ("straight", "halves")]
    assert all(torch.allclose(weights[0][k], weights[1][k], rtol=1e-5, atol=1e-7) for k in weights[0])
    trained = load_pipeline(tmp_path / "halves" / "model").transformer.state_dict()
    assert all(torch.equal(trained[k], weights[1][k]) for k in trained)


def test_bf16_autocast_trains_on_the_cpu_with_float32_weights_and_nearly_float32_loss(tmp_path, pairs, autoencoder):
    """mixed_precision bf16 is no longer GPU-only: on a CPU it autocasts the transformer (faster
    where the CPU has bf16 instructions), the weights, the optimiser and the saved model stay float32."""
    from safetensors.torch import load_file

    from anchordream_cosmos.scratch import build_scratch_model
    from anchordream_cosmos.training.objective import velocity_loss

    model = build_scratch_model(tmp_path / "model", autoencoder, **TINY)
    full = trainer_for(model, tmp_path / "float32", pairs, 2)
    half = trainer_for(model, tmp_path / "bf16", pairs, 2, mixed_precision="bf16")
    batch = full.sample_batch(0)
    with torch.no_grad():
        exact, rounded = float(velocity_loss(full, batch)), float(velocity_loss(half, batch))
    assert rounded != exact                                 # the autocast is on: bf16 rounds the matmuls
    assert rounded == pytest.approx(exact, rel=0.02)        # and only rounds them
    half.run()
    assert all(p.dtype == torch.float32 for p in half.trainable)
    log = json.loads((tmp_path / "bf16" / "loss.json").read_text())
    assert len(log["loss"]) == 2 and all(np.isfinite(log["loss"]))
    saved = load_file(str(tmp_path / "bf16" / "model" / "transformer" / "diffusion_pytorch_model.safetensors"))
    assert {t.dtype for t in saved.values()} == {torch.float32}


@pytest.mark.parametrize("ablation", ["no render", "no trajectory"])
def test_ablation_folders_load_and_train_a_step(tmp_path, pairs, autoencoder, ablation):
    from anchordream_cosmos.loading import load_pipeline
    from anchordream_cosmos.scratch import build_scratch_model

    changes, shape = {"no render": ({"anchored": False}, (0, 16)),
                      "no trajectory": ({"trajectory_length": 0}, (16, 0))}[ablation]
    model = build_scratch_model(tmp_path / "model", autoencoder, **{**TINY, **changes})
    config = load_pipeline(model).transformer.config
    assert (config.anchor_channels, config.trajectory_length) == shape
    trainer = trainer_for(model, tmp_path / "out", pairs, 1)
    batch = trainer.sample_batch(0)
    assert (batch.anchor is None) == (ablation == "no render")
    assert (batch.trajectory is None) == (ablation == "no trajectory")
    before = {n: p.detach().clone() for n, p in zip(trainer.names, trainer.trainable)}
    trainer.run()
    moved = {n for n, p in zip(trainer.names, trainer.trainable) if not torch.equal(p, before[n])}
    assert moved == set(before)   # the zero trajectory embedder too: it has gradients
    assert load_pipeline(tmp_path / "out" / "model").transformer.config.anchor_channels == config.anchor_channels


def test_a_trajectory_summary_trains_from_its_zero_start_and_is_saved_with_the_model(tmp_path, pairs, autoencoder):
    """Its last layer starts at zero, so the first step moves only that one; the second, the
    first layer too (its gradient goes through the last). The trained folder loads it back.
    (The default ``opening`` features: 9 values a step.)"""
    from anchordream_cosmos.loading import load_pipeline
    from anchordream_cosmos.scratch import build_scratch_model

    model = build_scratch_model(tmp_path / "model", autoencoder, **TINY, trajectory_summary=4)
    summary = load_pipeline(model).transformer.trajectory_embedder.summary
    assert summary[0].in_features == 4 * 9 and summary[2].out_features == 32 and not summary[2].weight.any()
    trainer = trainer_for(model, tmp_path / "out", pairs, 2)
    names = [n for n in trainer.names if ".summary." in n]
    assert len(names) == 4
    before = {n: p.detach().clone() for n, p in zip(trainer.names, trainer.trainable)}
    trainer.run()
    after = dict(zip(trainer.names, trainer.trainable))
    assert all(not torch.equal(after[n], before[n]) for n in names)
    saved = load_pipeline(tmp_path / "out" / "model").transformer.trajectory_embedder.summary
    assert torch.equal(saved[2].weight, after[next(n for n in names if n.endswith("summary.2.weight"))].detach())


def test_a_temporal_patch_gives_each_token_its_noisiest_frame_and_trains_and_generates(tmp_path, pairs, autoencoder,
                                                                                    arm):
    """Two latent frames a token (``anchordream-cosmos-init --temporal-patch 2``): half the
    tokens, so a window can reach further; windows must hold whole tokens."""
    from anchordream_cosmos.backbone import CosmosBackbone
    from anchordream_cosmos.loading import load_pipeline
    from anchordream_cosmos.model_folder import ModelFolder
    from anchordream_cosmos.scratch import build_scratch_model

    model = build_scratch_model(tmp_path / "model", autoencoder, **TINY, patch=(2, 2, 2))
    transformer = load_pipeline(model).transformer.eval()
    assert tuple(transformer.config.patch_size) == (2, 2, 2)
    gen = torch.Generator().manual_seed(0)
    shape = (1, 16, 4, 8, 8)
    inputs = dict(hidden_states=torch.randn(shape, generator=gen), anchor_latents=torch.randn(shape, generator=gen),
                  encoder_hidden_states=torch.randn(1, 4, transformer.config.text_embed_dim, generator=gen),
                  condition_mask=torch.zeros(1, 1, 4, 8, 8), padding_mask=torch.zeros(1, 1, 32, 32), return_dict=False)

    def velocity(levels):
        with torch.no_grad():
            return transformer(timestep=torch.tensor(levels).view(1, 1, -1, 1, 1), **inputs)[0]

    with torch.no_grad():
        one_level = transformer(timestep=torch.tensor([0.5]), **inputs)[0]
    torch.testing.assert_close(velocity([0.5, 0.5, 0.5, 0.5]), one_level)   # another broadcast: rounding
    # a clean conditioning frame beside a noisy one: the token is noisy
    torch.testing.assert_close(velocity([1e-4, 0.5, 0.5, 0.5]), velocity([0.5, 0.5, 0.5, 0.5]), rtol=0, atol=0)
    torch.testing.assert_close(velocity([0.5, 0.5, 0.2, 0.9]), velocity([0.5, 0.5, 0.9, 0.9]), rtol=0, atol=0)
    assert not torch.allclose(velocity([0.5, 0.5, 0.9, 0.9]), one_level, atol=1e-3)

    geometry = ModelFolder.read(model).geometry
    assert geometry.problems((32, 32), 8) == []
    assert geometry.problems((32, 32), 9) == [
        "window 9 makes 9 latent frames, which the transformer's temporal patch of 2 does not divide: use e.g. 10 frames"]
    trainer_for(model, tmp_path / "out", pairs, 2, window=8).run()

    backbone = CosmosBackbone(arm, model=tmp_path / "out" / "model", device="cpu", safety_checker="none",
                              max_sequence_length=32)
    render = np.random.default_rng(0).integers(0, 256, (12, 32, 32, 3), dtype=np.uint8)
    frames = backbone.generate(render, "pick up the cube", make_trajectory(12),   # two windows, one frame shared
                               GenerationSettings(steps=2, guidance=1.0, window=8, condition_frames=1)).frames
    assert frames.shape == (12, 32, 32, 3)
    with pytest.raises(AnchorDreamError, match="temporal patch of 2"):
        backbone.generate(render, "pick up the cube", make_trajectory(12),
                          GenerationSettings(steps=2, guidance=1.0, window=9))


def test_a_folder_whose_vae_is_another_class_is_refused(tmp_path, autoencoder):
    from anchordream_cosmos.model_folder import ModelFolder
    from anchordream_cosmos.scratch import build_scratch_model

    model = build_scratch_model(tmp_path / "model", autoencoder, **TINY)
    shutil.copytree(model, tmp_path / "other")
    config = json.loads((tmp_path / "other" / "vae" / "config.json").read_text())
    (tmp_path / "other" / "vae" / "config.json").write_text(json.dumps({**config, "_class_name": "AutoencoderKL"}))
    with pytest.raises(AnchorDreamError, match="names the class 'AutoencoderKL', not one of AutoencoderKLWan"):
        ModelFolder.read(tmp_path / "other")
