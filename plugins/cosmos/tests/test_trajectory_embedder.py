"""The trajectory tokens' input: a rotation representation that stays continuous where a
top-down gripper lives, and feature standardisation that leaves padding as it was."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from anchordream.errors import AnchorDreamError
from anchordream.generation import trajectory_features
from anchordream.trajectory import Trajectory


class TopDown:
    """A gripper pointing down (180 degrees about x), tilted by q[0] radians about x: the
    quaternion's w is -sin(q/2), so it crosses 0 as the tilt does."""

    max_opening = 0.08

    def fk(self, q, frame="tcp"):
        a = np.pi + q[0]
        c, s = np.cos(a), np.sin(a)
        pose = np.eye(4)
        pose[:3, :3] = [[1, 0, 0], [0, c, -s], [0, s, c]]
        pose[:3, 3] = [0.55, 0.0, 0.1]
        return pose


def test_rotation_6d_is_continuous_where_the_quaternion_flips_sign():
    tilt = np.linspace(-0.05, 0.05, 21)[:, None]   # 3 degrees either way of straight down
    traj = Trajectory(joints=tilt, gripper=np.full(21, 0.04), fps=10, embodiment="topdown")
    quat = trajectory_features(traj, TopDown(), mode="opening")
    six = trajectory_features(traj, TopDown(), mode="rotation_6d")
    assert np.abs(np.diff(quat[:, 3])).max() > 1.9       # qx jumps from -1 to +1 (w >= 0)
    assert six.shape == (21, 10) and np.abs(np.diff(six[:, 3:9], axis=0)).max() < 0.01
    np.testing.assert_allclose(six[10, 3:9], [1, 0, 0, 0, -1, 0], atol=1e-6)   # straight down: R's columns
    np.testing.assert_allclose(six[:, 9], 0.5)


def _embedder(padding="zero", dim=11, **kw):
    from anchordream_cosmos.trajectory_embedder import TrajectoryEmbedder

    emb = TrajectoryEmbedder(dim, 4, 6, padding, **kw)
    torch.nn.init.normal_(emb.proj.weight, generator=torch.Generator().manual_seed(0))
    torch.nn.init.normal_(emb.proj.bias, generator=torch.Generator().manual_seed(1))
    return emb


@pytest.mark.parametrize("padding", ["zero", "bias"])
def test_standardised_rows_enter_the_layer_as_z_scores_and_padding_stays_what_it_was(padding):
    rng = np.random.default_rng(0)
    shift, scale = rng.normal(size=11).tolist(), rng.uniform(0.5, 2, 11).tolist()
    emb, raw = _embedder(padding, shift=shift, scale=scale), _embedder(padding)
    features = torch.from_numpy(rng.normal(size=(1, 4, 11)).astype(np.float32))
    mask = torch.tensor([[1.0, 1.0, 1.0, 0.0]])
    features[0, 3] = 0   # padding: zero features, mask 0
    tokens = emb(features, mask)
    z = (features - torch.tensor(shift)) / torch.tensor(scale)
    torch.testing.assert_close(tokens[0, :3], raw(z, mask)[0, :3])
    padded = torch.zeros(6) if padding == "zero" else emb.proj.bias.detach()
    torch.testing.assert_close(tokens[0, 3], padded)   # as an unstandardised embedder pads


def test_standardisation_is_each_columns_mean_and_floored_spread_then_the_flag_as_is():
    from anchordream_cosmos.trajectory_embedder import standardisation

    episodes = [np.array([[0.5, 0.0, 1.0], [0.7, 0.0, 1.0]]), np.array([[0.6, 0.001, 1.0]])]
    shift, scale = standardisation(episodes)
    np.testing.assert_allclose(shift, [0.6, 1 / 3000, 1.0, 0.0])
    np.testing.assert_allclose(scale, [np.std([0.5, 0.7, 0.6]), 0.05, 0.05, 1.0])


def test_a_bad_standardisation_is_refused_in_one_line():
    from anchordream_cosmos.trajectory_embedder import TrajectoryEmbedder

    with pytest.raises(AnchorDreamError, match="give both or neither"):
        TrajectoryEmbedder(9, 4, 6, shift=[0.0] * 9)
    with pytest.raises(AnchorDreamError, match="need 9 values each"):
        TrajectoryEmbedder(9, 4, 6, shift=[0.0] * 8, scale=[1.0] * 8)
    with pytest.raises(AnchorDreamError, match="scales positive"):
        TrajectoryEmbedder(9, 4, 6, shift=[0.0] * 9, scale=[0.0] * 9)


def test_resampling_renormalises_quaternions_only():
    from anchordream_cosmos.trajectory_embedder import fixed_length

    six = np.tile(np.r_[0.5, 0, 0.1, 0.6, 0.8, 0, -0.8, 0.6, 0, 1.0, 1.0], (20, 1)).astype(np.float32)
    out, mask = fixed_length(six, 8)
    assert mask.tolist() == [1.0] * 8
    np.testing.assert_allclose(out, six[:8])   # a constant trajectory resamples to itself: no renormalising
    quat = np.tile(np.r_[0.5, 0, 0.1, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0], (20, 1)).astype(np.float32)
    np.testing.assert_allclose(fixed_length(quat, 8)[0][:, 3:7], np.tile([0, 0, 1 / 2 ** 0.5, 1 / 2 ** 0.5], (8, 1)),
                               atol=1e-6)


def test_another_feature_mode_gets_a_new_unstandardised_embedder():
    from anchordream_cosmos.trajectory_embedder import set_embedder_mode
    from anchordream_cosmos.transformer import AnchoredCosmosTransformer3DModel

    shift, scale = [0.1] * 11, [2.0] * 11
    model = AnchoredCosmosTransformer3DModel(
        in_channels=9, out_channels=4, num_attention_heads=2, attention_head_dim=16, num_layers=1,
        text_embed_dim=16, adaln_lora_dim=4, anchor_channels=4, trajectory_length=4, trajectory_feature_dim=11,
        trajectory_feature_shift=shift, trajectory_feature_scale=scale)
    assert model.trajectory_embedder.mode == "rotation_6d" and model.trajectory_embedder.config.scale == scale
    set_embedder_mode(model, "opening", "zero")
    assert model.trajectory_embedder.config.shift is None and model.config.trajectory_feature_shift is None
    assert model.config.trajectory_feature_dim == 9


def test_a_summary_reads_the_real_rows_at_evenly_spaced_steps_and_starts_at_zero():
    rng = np.random.default_rng(2)
    shift, scale = rng.normal(size=11).tolist(), rng.uniform(0.5, 2, 11).tolist()
    emb = _embedder(shift=shift, scale=scale, summary_steps=3, summary_dim=8)
    features = torch.from_numpy(rng.normal(size=(2, 4, 11)).astype(np.float32))
    mask = torch.tensor([[1.0, 1.0, 1.0, 0.0], [1.0, 1.0, 1.0, 1.0]])
    assert torch.equal(emb.summarise(features, mask), torch.zeros(2, 8))   # its last layer starts at zero
    torch.nn.init.normal_(emb.summary[2].weight, generator=torch.Generator().manual_seed(3))
    z = (features - torch.tensor(shift)) / torch.tensor(scale)
    picked = torch.stack([z[0, [0, 1, 2]], z[1, [0, 2, 3]]])   # 3 real rows: all; 4: first, round(1.5), last
    torch.testing.assert_close(emb.summarise(features, mask), emb.summary(picked.flatten(1)))
    moved = features.clone()
    moved[0, 3] = 5.0   # a padded row is not read
    torch.testing.assert_close(emb.summarise(moved, mask), emb.summarise(features, mask))
    assert _embedder().summarise(features, mask) is None
    with pytest.raises(AnchorDreamError, match="step count and a width"):
        _embedder(summary_steps=3)


@pytest.mark.parametrize("temporal_patch", [1, 2])
def test_a_summary_conditions_each_sample_through_the_timestep_embedding(temporal_patch):
    """Zero at the start (the model is the one without it); once trained, two trajectories give
    two outputs although the tokens are still zero, and a batch of two samples with per-frame
    noise levels gives each the output it gets alone (each sample's summary on its own frames)."""
    from anchordream_cosmos.transformer import AnchoredCosmosTransformer3DModel

    torch.manual_seed(0)
    model = AnchoredCosmosTransformer3DModel(
        in_channels=9, out_channels=4, num_attention_heads=2, attention_head_dim=16, num_layers=1,
        text_embed_dim=16, adaln_lora_dim=4, anchor_channels=4, trajectory_length=4, trajectory_feature_dim=11,
        patch_size=(temporal_patch, 2, 2), trajectory_summary_steps=2).eval()
    assert model.trajectory_embedder.summary[0].in_features == 22 and model.trajectory_embedder.summary[2].out_features == 32
    g = torch.Generator().manual_seed(1)
    latents, anchor = torch.randn(2, 4, 2, 8, 8, generator=g), torch.randn(2, 4, 2, 8, 8, generator=g)
    text, traj = torch.randn(2, 3, 16, generator=g), torch.randn(2, 4, 11, generator=g)
    mask = torch.ones(2, 4)
    timestep = torch.tensor([[0.3, 0.5], [0.7, 0.9]]).view(2, 1, 2, 1, 1)   # per latent frame

    def run(i, trajectory=traj):
        b = len(range(2)[i])
        with torch.no_grad():
            return model(latents[i], timestep[i], text[i], anchor_latents=anchor[i], trajectory=trajectory[i],
                         trajectory_mask=mask[i], condition_mask=torch.zeros(b, 1, 2, 8, 8),
                         padding_mask=torch.zeros(1, 1, 8, 8), return_dict=False)[0]

    other = traj.flip(0)
    torch.testing.assert_close(run(slice(0, 1), other), run(slice(0, 1)), rtol=0, atol=0)
    torch.nn.init.normal_(model.trajectory_embedder.summary[2].weight, std=0.5, generator=g)
    assert (run(slice(0, 1), other) - run(slice(0, 1))).abs().max() > 1e-3
    both = run(slice(0, 2))
    torch.testing.assert_close(both[:1], run(slice(0, 1)), rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(both[1:], run(slice(1, 2)), rtol=1e-4, atol=1e-5)
    assert model._summary is None   # cleared after each call


def test_a_summary_needs_the_trajectory_embedder():
    from anchordream_cosmos.transformer import AnchoredCosmosTransformer3DModel

    with pytest.raises(AnchorDreamError, match="trajectory_length > 0"):
        AnchoredCosmosTransformer3DModel(in_channels=9, out_channels=4, num_attention_heads=2, attention_head_dim=16,
                                         num_layers=1, text_embed_dim=16, adaln_lora_dim=4, anchor_channels=4,
                                         trajectory_length=0, trajectory_summary_steps=2)


def test_a_model_with_a_summary_keeps_its_feature_mode():
    """The summary's input width is the mode's: another mode is refused in one line, not rebuilt."""
    from anchordream_cosmos.trajectory_embedder import set_embedder_mode
    from anchordream_cosmos.transformer import AnchoredCosmosTransformer3DModel

    model = AnchoredCosmosTransformer3DModel(
        in_channels=9, out_channels=4, num_attention_heads=2, attention_head_dim=16, num_layers=1,
        text_embed_dim=16, adaln_lora_dim=4, anchor_channels=4, trajectory_length=4, trajectory_feature_dim=11,
        trajectory_summary_steps=2)
    with pytest.raises(AnchorDreamError, match="summary trained on 'rotation_6d'"):
        set_embedder_mode(model, "opening", "zero")
    assert model.trajectory_embedder.mode == "rotation_6d" and model.trajectory_embedder.summary is not None
    set_embedder_mode(model, "rotation_6d", "bias")   # the same mode: only the padding changes
    assert model.trajectory_embedder.config.padding == "bias" and model.trajectory_embedder.summary is not None
