"""Saving and loading the expanded model and its LoRA adapters changes nothing."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from anchordream.generation import GenerationSettings
from anchordream.errors import AnchorDreamError

from .conftest import make_render, make_trajectory

SETTINGS = GenerationSettings(steps=2, guidance=2.0, window=9, seed=11)
PROMPT = "stack the blocks"


def _backbone(model, arm, **kw):
    from anchordream_cosmos.backbone import CosmosBackbone

    return CosmosBackbone(arm, model=model, device="cpu", safety_checker="none", trajectory_length=16, **kw)


def _generate(backbone):
    return backbone.generate(make_render(9, seed=4), PROMPT, make_trajectory(9), SETTINGS).frames


def test_expanded_model_round_trips(stock_model, arm, tmp_path):
    from anchordream_cosmos.loading import save_model

    first = _backbone(stock_model, arm, anchor_init="copy")
    with torch.no_grad():  # trained-looking anchor weights, so the round trip has something to keep
        first.transformer.trajectory_embedder.proj.weight.normal_(0, 1.0)
    save_model(first.pipe, tmp_path / "anchored")
    again = _backbone(tmp_path / "anchored", arm)
    assert type(again.transformer).__name__ == "AnchoredCosmosTransformer3DModel"
    assert again.transformer.config.anchor_init == "copy"
    assert again.transformer.config.trajectory_length == 16
    for (k, a), (_, b) in zip(first.transformer.state_dict().items(), again.transformer.state_dict().items()):
        assert torch.equal(a, b), k
    assert np.array_equal(_generate(first), _generate(again))


def test_zero_init_is_recorded_and_kept(stock_model, arm, tmp_path):
    from anchordream_cosmos.loading import save_model

    zero = _backbone(stock_model, arm, anchor_init="zero")
    save_model(zero.pipe, tmp_path / "zero")
    again = _backbone(tmp_path / "zero", arm, anchor_init="copy")  # the saved model's own init wins
    assert again.transformer.config.anchor_init == "zero"
    _, anchor = again.transformer._anchor_columns()
    assert again.transformer.patch_embed.proj.weight[:, anchor].abs().max() == 0


@pytest.fixture
def trained_adapter(stock_model, arm, tmp_path):
    """A LoRA adapter with non-zero weights and changed anchor modules, saved."""
    from anchordream_cosmos.lora import add_lora, save_adapter

    backbone = _backbone(stock_model, arm)
    add_lora(backbone.transformer, "default")
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for name, p in backbone.transformer.named_parameters():
            if "lora_B" in name or name.startswith(("patch_embed.", "trajectory_embedder.")):
                p.add_(torch.randn(p.shape, generator=gen) * 0.05)
    folder = save_adapter(backbone.transformer, tmp_path / "adapter", fingerprint=backbone.fingerprint)
    return backbone, folder


def test_lora_adapter_round_trips_and_merges(stock_model, arm, trained_adapter):
    trained, folder = trained_adapter
    assert sorted(p.name for p in folder.iterdir()) == ["adapter_config.json", "lora.safetensors",
                                                        "modules.safetensors"]
    expected = _generate(trained)
    base = _generate(_backbone(stock_model, arm))
    assert not np.array_equal(expected, base)
    loaded = _backbone(stock_model, arm, lora=[folder])
    assert np.array_equal(_generate(loaded), expected)
    merged = _backbone(stock_model, arm, lora=[folder], merge_lora=True)
    assert not any("lora_" in k for k in merged.transformer.state_dict())
    assert np.abs(_generate(merged).astype(int) - expected.astype(int)).max() <= 1


def test_an_adapter_says_which_renders_it_was_trained_on_and_a_run_rendering_otherwise_is_refused(
        stock_model, trained_adapter):
    import json

    from anchordream_cosmos.params import CosmosParams

    backbone, folder = trained_adapter
    assert json.loads((folder / "adapter_config.json").read_text())["render_key_state_ghost"] == 0.0
    params = CosmosParams(model=stock_model, lora=[folder], safety_checker="none")
    assert params.check_run((32, 32), 9, {}) == []
    [problem] = params.check_run((32, 32), 9, {"key_state_ghost": 0.6})
    assert "key_state_ghost 0, but the manifest renders with 0.6" in problem
    backbone.transformer.register_to_config(render_key_state_ghost=0.6)   # as the trainer records a ghosted run
    from anchordream_cosmos.lora import save_adapter

    ghosted = save_adapter(backbone.transformer, folder.parent / "ghosted", fingerprint=backbone.fingerprint)
    ghosted_params = CosmosParams(model=stock_model, lora=[ghosted], safety_checker="none")
    assert ghosted_params.check_run((32, 32), 9, {"key_state_ghost": 0.6}) == []
    assert "set render.params.key_state_ghost: 0.6" in ghosted_params.check_run((32, 32), 9, {})[0]


def test_several_adapters_weighted(stock_model, arm, trained_adapter):
    _, folder = trained_adapter
    both = _backbone(stock_model, arm, lora=[folder, folder], lora_weights=[0.5, 0.5])
    single = _backbone(stock_model, arm, lora=[folder])
    assert both.adapters == ["adapter0", "adapter1"]
    # two halves of the same adapter add up to the adapter (LoRA is linear in its weight)
    assert np.abs(_generate(both).astype(int) - _generate(single).astype(int)).max() <= 1


def test_adapter_for_another_base_is_refused(other_model, arm, trained_adapter):
    _, folder = trained_adapter
    with pytest.raises(AnchorDreamError, match="another base model"):
        _backbone(other_model, arm, lora=[folder])
