"""Rolling out LeRobot policies in robosuite: the execution of 8-d joint targets checked with a
recorded Lift demo's own targets (it succeeds; holding still fails), and the checkpoint path with
a tiny random ACT saved as lerobot-train saves one (loaded from its folder, rolled out, a video)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from anchordream.errors import AnchorDreamError

pytest.importorskip("lerobot", reason="LeRobot is not installed")

#: the lift fixture's demos are at 20 Hz; every 4th step is a 5 fps frame
EVERY = 4


def demo_frames(out):
    """demo_0's 5 fps frames (joints, opening) as the 8-d states, its recorded seed and its first
    MuJoCo state (restored over the seed's scene: the arm's joints after the recorder's OSC
    opening steps differ a hair from the joint controller's)."""
    import h5py

    attempts = json.loads((out / "record.json").read_text())["attempts"]
    seed = [a["seed"] for a in attempts if a["success"]][0]   # demo_0: the first that succeeded
    with h5py.File(out / "Lift.hdf5", "r") as f:
        demo = f["data/demo_0"]
        joints = np.asarray(demo["obs/robot0_joint_pos"])[::EVERY]
        opening = np.abs(np.asarray(demo["obs/robot0_gripper_qpos"])[::EVERY]).sum(1)
        first = np.asarray(demo["states"][0])
        assert int(demo.attrs["seed"]) == seed
    return np.c_[joints, opening], seed, first


def test_a_seed_gives_one_scene(lift):
    from anchordream_robosuite.policy import make_rollout_env, start_episode
    from anchordream_robosuite.scene import object_poses

    for placement in (None, 0.1):
        env = make_rollout_env("Lift", [], 64, 64, placement)
        try:
            scenes = []
            for seed in (10000, 10000, 10001):
                start_episode(env, seed)
                scenes.append(np.r_[object_poses(env, "Lift")["object0"][:3, 3], env.sim.data.qpos[:7]])
            assert np.array_equal(scenes[0], scenes[1]) and not np.allclose(scenes[0], scenes[2])
        finally:
            env.close()


def test_a_recorded_seed_names_its_demos_scene(lift):
    """The recorder seeds robosuite's own generators (scene.seed_scene): a demo's recorded seed
    places the cube where the demo had it, in any env of the task."""
    import h5py
    from anchordream_robosuite.policy import make_rollout_env, start_episode

    out, _ = lift
    _, seed, _ = demo_frames(out)
    with h5py.File(out / "Lift.hdf5", "r") as f:
        recorded = np.asarray(f["data/demo_0/obs/cube_pos"][0])
    env = make_rollout_env("Lift", [], 64, 64)
    try:
        start_episode(env, seed)
        np.testing.assert_allclose(env.sim.data.body_xpos[env.sim.model.body_name2id("cube_main")], recorded,
                                   atol=1e-4)
    finally:
        env.close()


def test_a_demos_own_joint_targets_succeed_and_holding_still_fails(lift):
    from anchordream_robosuite.policy import make_rollout_env, run_episode

    out, _ = lift
    state, seed, first = demo_frames(out)
    action = np.r_[state[1:], state[-1:]]            # the next frame's joints and opening
    threshold = float(action[:, 7].min() + action[:, 7].max()) / 2
    calls = []

    def replay(obs, k):
        calls.append(k)
        return action[min(k, len(action) - 1)]

    env = make_rollout_env("Lift", [], 64, 64)
    try:
        ep = run_episode(env, seed, replay, gripper_threshold=threshold, fps=5, max_seconds=10, initial_state=first)
        assert ep.success, ep
        assert calls == list(range(len(calls))) and ep.steps <= len(state) * EVERY + 10
        still = np.r_[state[0, :7], action[:, 7].max()]   # hold the first joints, the gripper open
        idle = run_episode(env, seed, lambda obs, k: still, gripper_threshold=threshold, max_seconds=2,
                           initial_state=first)
        assert not idle.success and idle.steps == 40
        with pytest.raises(AnchorDreamError, match="gave 7 values"):
            run_episode(env, seed, lambda obs, k: still[:7], gripper_threshold=threshold, max_seconds=1)
    finally:
        env.close()


@pytest.fixture(scope="module")
def tiny_act(lift, tmp_path_factory):
    """A random ACT (tiny dims) on the state and agentview at 64x64, its processors built from the
    lift dataset's stats (the 8-d joint-target action's taken from the state's), saved as
    lerobot-train saves a checkpoint: <output_dir>/checkpoints/000004/pretrained_model, and last."""
    import torch
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    out, _ = lift
    stats = json.loads((out / "lerobot" / "meta" / "stats.json").read_text())
    keep = ("min", "max", "mean", "std")
    stats = {k: {s: np.asarray(stats[k][s], dtype=np.float32) for s in keep}
             for k in ("observation.state", "observation.images.agentview")}
    stats["action"] = dict(stats["observation.state"])
    config = ACTConfig(
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (8,)),
                        "observation.images.agentview": PolicyFeature(FeatureType.VISUAL, (3, 64, 64))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (8,))},
        dim_model=32, n_heads=2, dim_feedforward=64, n_encoder_layers=1, n_decoder_layers=1,
        n_vae_encoder_layers=1, latent_dim=8, chunk_size=4, n_action_steps=4,
        pretrained_backbone_weights=None, device="cpu")
    torch.manual_seed(0)
    policy = ACTPolicy(config)
    pre, post = make_pre_post_processors(config, dataset_stats=stats)
    run = tmp_path_factory.mktemp("act") / "train"
    model = run / "checkpoints" / "000004" / "pretrained_model"
    policy.save_pretrained(model)
    pre.save_pretrained(model)
    post.save_pretrained(model)
    (run / "checkpoints" / "last").symlink_to("000004")
    return run, stats


def test_a_checkpoint_rolls_out_with_a_video(tiny_act, tmp_path):
    from anchordream.video import read_video
    from anchordream_robosuite.policy import resolve_checkpoint, rollout

    run, stats = tiny_act
    model = (run / "checkpoints" / "000004" / "pretrained_model").resolve()
    for given in (run, run / "checkpoints", run / "checkpoints" / "last", run / "checkpoints" / "000004", model):
        assert resolve_checkpoint(given) == model
    lines = []
    result = rollout(run, "Lift", [10000], max_seconds=2, videos=1, out=tmp_path, log=lines.append)
    assert result.seeds == [10000] and len(result.successes) == 1 and isinstance(result.successes[0], bool)
    assert result.fps == 5 and result.cameras == ["agentview"] and 0 < result.steps[0] <= 40
    opening = stats["observation.state"]
    assert result.gripper_threshold == pytest.approx(float(opening["min"][7] + opening["max"][7]) / 2)
    assert len(lines) == 2 and "seed 10000" in lines[-1]
    (video,) = result.videos
    assert video == tmp_path / "seed_10000.mp4"
    frames, fps = read_video(video)
    assert frames.shape[1:] == (64, 64, 3) and fps == pytest.approx(5)
    assert len(frames) == result.steps[0] // 4 + 1 and frames.std() > 10   # a scene is drawn
    assert json.loads(json.dumps(result.to_dict()))["episodes"] == 1


def test_the_cli_writes_rollouts_json(tiny_act, tmp_path, capsys):
    from anchordream_robosuite.policy import main

    run, _ = tiny_act
    assert main([str(run), "--episodes", "1", "--seed-start", "10001", "--max-seconds", "0.5",
                 "--videos", "0", "--gripper-threshold", "0.05", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "rollouts.json").read_text())
    assert summary["seeds"] == [10001] and summary["gripper_threshold"] == 0.05 and summary["videos"] == []
    assert "Lift: success rate" in capsys.readouterr().out


def test_bad_checkpoints_say_what_is_wrong(tiny_act, tmp_path, capsys):
    from anchordream_robosuite.policy import LoadedPolicy, main

    with pytest.raises(AnchorDreamError, match="checkpoint .*nowhere not found; pass lerobot-train's output folder"):
        LoadedPolicy(tmp_path / "nowhere", "Lift")
    assert main([str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: checkpoint") and err.count("\n") == 1
    with pytest.raises(AnchorDreamError, match="holds no LeRobot checkpoint"):
        LoadedPolicy(tmp_path, "Lift")

    run, _ = tiny_act
    model = run / "checkpoints" / "000004" / "pretrained_model"

    def edited(name, edit):
        copy = tmp_path / name
        shutil.copytree(model, copy)
        config = json.loads((copy / "config.json").read_text())
        edit(config)
        (copy / "config.json").write_text(json.dumps(config))
        return copy

    def no_state(c):
        del c["input_features"]["observation.state"]

    def osc_action(c):
        c["output_features"]["action"]["shape"] = [7]

    with pytest.raises(AnchorDreamError, match=r"takes observation.images.agentview \(3, 64, 64\); the rollout feeds"):
        LoadedPolicy(edited("no_state", no_state), "Lift")
    with pytest.raises(AnchorDreamError, match=r"predicts action of shape \(7,\); the rollout executes 8"):
        LoadedPolicy(edited("osc", osc_action), "Lift")
    (tmp_path / "lonely").mkdir()
    shutil.copy(model / "config.json", tmp_path / "lonely" / "config.json")
    with pytest.raises(AnchorDreamError, match="lacks policy_preprocessor.json, policy_postprocessor.json, "
                                               "model.safetensors; pass a pretrained_model folder"):
        LoadedPolicy(tmp_path / "lonely", "Lift")


def test_a_camera_the_task_lacks_is_named(tiny_act, tmp_path):
    from anchordream_robosuite.policy import rollout

    run, _ = tiny_act
    copy = tmp_path / "model"
    shutil.copytree(run / "checkpoints" / "000004" / "pretrained_model", copy)
    config = json.loads((copy / "config.json").read_text())
    config["input_features"]["observation.images.nosuch"] = config["input_features"].pop("observation.images.agentview")
    (copy / "config.json").write_text(json.dumps(config))
    with pytest.raises(AnchorDreamError, match="robosuite's Lift has no camera nosuch .*its cameras: frontview"):
        rollout(copy, "Lift", [10000], max_seconds=0.5, log=lambda *_: None)
