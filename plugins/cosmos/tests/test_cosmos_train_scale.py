"""What lets training scale, on the tiny model: gradient checkpointing, T5 run once, VAE latents cached.

Each is pinned against the plain computation: the same gradients, the same losses; and what a
step no longer needs (T5, the VAE, the frames) is shown gone.
"""

from __future__ import annotations

import weakref

import pytest
import torch
from safetensors import safe_open

from .conftest import TRAIN_WINDOW, train_manifest

@pytest.fixture(scope="module")
def make(train_folder):
    """make(output, **train.params) -> a trainer on two seed demos and the tiny model."""
    from anchordream_cosmos.training import build_trainer

    from anchordream.config import load_manifest
    from anchordream.stages import RunContext

    def make(output, steps=3, **params):
        path = train_manifest(train_folder, output, steps=steps, **{"checkpoint_every": 100, **params})
        return build_trainer(RunContext.from_manifest(load_manifest(path)))

    make.root = train_folder
    return make


class NoVAE:
    """Stands in for the VAE after setup: any use is a failure."""

    def __getattr__(self, name):
        raise AssertionError(f"a training step used the VAE ({name})")


def gradients(trainer, batch):
    trainer.optimizer.zero_grad(set_to_none=True)
    from anchordream_cosmos.training.objective import velocity_loss

    velocity_loss(trainer, batch).backward()
    return {n: p.grad.clone() for n, p in zip(trainer.names, trainer.trainable)}


def test_gradient_checkpointing_gives_the_gradients_without_it(make, monkeypatch):
    plain, checkpointed = make("plain", gradient_checkpointing=False), make("ckpt", gradient_checkpointing=True)
    assert not plain.transformer.gradient_checkpointing and checkpointed.transformer.gradient_checkpointing
    for trainer in (plain, checkpointed):   # LoRA B starts at 0: one step so that every gradient is alive
        trainer.train_step(trainer.sample_batch(0))
    recomputed = []
    original = torch.utils.checkpoint.checkpoint
    monkeypatch.setattr(torch.utils.checkpoint, "checkpoint", lambda *a, **k: recomputed.append(1) or original(*a, **k))
    batch = plain.sample_batch(1)
    ours, theirs = gradients(checkpointed, batch), gradients(plain, batch)
    assert len(recomputed) == checkpointed.transformer.config.num_layers   # every block, once
    assert ours.keys() == theirs.keys() and all(theirs[n].abs().sum() > 0 for n in theirs)
    for name in ours:
        assert torch.allclose(ours[name], theirs[name], rtol=1e-5, atol=1e-7), name


def test_gradient_checkpointing_is_on_by_default_only_on_a_gpu(make):
    assert not make("default").transformer.gradient_checkpointing   # this CPU


def test_cached_latents_give_the_losses_of_encoding_every_step_and_a_step_never_uses_the_vae(make):
    from anchordream_cosmos.training.window_latents import CachedWindows, EncodedWindows

    encoded = make("encoded", latent_cache=False)
    assert isinstance(encoded.windows, EncodedWindows) and not (make.root / "encoded" / "latents").exists()
    expected = encoded.run()["loss"]

    cached = make("cached", steps=4)
    assert isinstance(cached.windows, CachedWindows)
    assert not hasattr(cached.episodes[0], "real")   # frames let go: streamed from the cache
    cached.pipe.__dict__["vae"] = NoVAE()   # bypasses the pipeline's component registration
    assert cached.run()["loss"][:3] == expected


def test_the_text_encoder_runs_once_and_is_released(make, monkeypatch):
    from anchordream_cosmos.training import trainer as trainer_module

    released = []
    original = trainer_module._release_text_encoder
    monkeypatch.setattr(trainer_module, "_release_text_encoder",
                        lambda pipe: released.append(weakref.ref(pipe.text_encoder)) or original(pipe))
    trainer = make("text")
    assert trainer.pipe.text_encoder is None and released and released[0]() is None   # freed, not just unset
    assert set(trainer.embeds) == {"", "pick up the cube and place it on the target"}
    trainer.run()   # steps without T5


def test_the_latent_cache_holds_each_drawable_window_and_is_reused(make, monkeypatch):
    from anchordream_cosmos.pipeline import AnchoredVideo2WorldPipeline
    from anchordream_cosmos.training.window_latents import window_starts

    first = make("strided", window_stride=4)
    files = sorted((make.root / "strided" / "latents").glob("*.safetensors"))
    assert len(files) == 2
    rows = {}
    for episode, path in zip(first.episodes, first.windows.paths):
        with safe_open(str(path), framework="pt") as f:
            rows[episode.id] = f.get_tensor("real")
            assert f.get_slice("render").get_shape() == list(rows[episode.id].shape)
        starts = window_starts(episode.length, TRAIN_WINDOW, 4)
        assert rows[episode.id].shape[0] == len(starts) == (episode.length - TRAIN_WINDOW) // 4 + 1
    batch = first.sample_batch(0)
    for x0, episode in zip(batch.x0, batch.episodes):   # each sample is one cached row (a start of 4k)
        assert any(torch.equal(x0, row) for row in rows[episode])

    def no_encoding(*args, **kwargs):
        raise AssertionError("the cache was encoded again")

    monkeypatch.setattr(AnchoredVideo2WorldPipeline, "encode_render", no_encoding)
    again = make("strided", window_stride=4)
    assert torch.equal(again.sample_batch(0).x0, batch.x0)

    files[0].write_bytes(files[0].read_bytes()[:100])   # damaged: encoded again
    monkeypatch.undo()
    repaired = make("strided", window_stride=4)
    assert torch.equal(repaired.sample_batch(0).x0, batch.x0)
