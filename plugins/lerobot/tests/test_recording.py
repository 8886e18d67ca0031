"""Real recorders' datasets in and out in their own units and action spaces.

The seed datasets are recorded with LeRobot's own API (``LeRobotDataset.create / add_frame /
save_episode / finalize``) in the layouts LeRobot's drivers write: an SO-101 follower
(degrees, gripper 0..100, 30 fps) and a PiPER driver (SDK units: millidegrees, micrometres of
opening, some joints' signs flipped in the actions). Read, then written back with an identity
expansion (the seeds are the trajectories), the actions must come out as recorded.
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

import anchordream
from anchordream.errors import AnchorDreamError
from anchordream.trajectory import Trajectory

pytest.importorskip("lerobot")

SO101_NAMES = ["shoulder_pan.pos", "shoulder_lift.pos", "elbow_flex.pos", "wrist_flex.pos", "wrist_roll.pos",
               "gripper.pos"]
SO101_RECORDING = {
    "robot_type": "so101_follower", "fps": 30, "state": "observation.state", "action": "action",
    "action_kind": "absolute_joints",
    "joints": [{"feature": n, "unit": "deg", "sign": 1, "offset": 0.0} for n in SO101_NAMES[:5]],
    "gripper": {"feature": "gripper.pos", "range": [0, 100]},
}
PIPER_NAMES = [f"joint_{i}.pos" for i in range(1, 7)] + ["gripper.pos"]
PIPER_FLIPPED = [1, 4]          # joint_2 and joint_5 have the other sign in the actions
SIZE = 32


def record(root: Path, *, robot_type: str, fps: int, names: list[str], states: list[np.ndarray],
           actions: list[np.ndarray], size: int = SIZE, task: str = "pick up the cube",
           action_names: list[str] | None = None) -> Path:
    """A dataset the way ``lerobot-record`` writes one: state, action (named as the state
    unless ``action_names``), one camera video."""
    from anchordream_lerobot.writer import quiet_lerobot
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    quiet_lerobot()
    features = {
        "observation.state": {"dtype": "float32", "shape": (len(names),), "names": names},
        "action": {"dtype": "float32", "shape": (len(action_names or names),), "names": action_names or names},
        "observation.images.front": {"dtype": "video", "shape": (size, size, 3),
                                     "names": ["height", "width", "channels"]},
    }
    ds = LeRobotDataset.create(f"local/{root.name}", fps=fps, features=features, root=root,
                               robot_type=robot_type, use_videos=True, video_backend="pyav")
    y, x = np.mgrid[:size, :size]
    for state, action in zip(states, actions):
        for t in range(len(state)):
            image = np.stack([(x * 6 + t * 9) % 256, y * 7, np.full_like(x, 90)], -1).astype(np.uint8)
            ds.add_frame({"observation.state": state[t].astype(np.float32),
                          "action": action[t].astype(np.float32), "observation.images.front": image, "task": task})
        ds.save_episode()
    ds.finalize()
    return root


def next_state(state: np.ndarray) -> np.ndarray:
    return np.concatenate([state[1:], state[-1:]])


def so101_states(rng, lengths=(24, 30)) -> list[np.ndarray]:
    out = []
    for n in lengths:
        t = np.linspace(0, 1, n)[:, None]
        # inside the SO-101's joint limits, so seed cleaning keeps every frame as recorded
        joints = rng.uniform(-20, 20, 5) + 25 * np.sin(2 * np.pi * (t + rng.uniform(0, 1, 5)))
        grip = 50 + 45 * np.cos(2 * np.pi * t)
        out.append(np.concatenate([joints, grip], axis=1))
    return out


@pytest.fixture(scope="module")
def so101(tmp_path_factory) -> tuple[Path, list[np.ndarray], list[np.ndarray]]:
    states = so101_states(np.random.default_rng(0))
    actions = [next_state(s) for s in states]
    root = record(tmp_path_factory.mktemp("so101") / "seed", robot_type="so101_follower", fps=30,
                  names=SO101_NAMES, states=states, actions=actions)
    return root, states, actions


def identity_episodes(reader, path: Path, trajectories: list[Trajectory], robot=None) -> list[dict]:
    """The write stage's episodes for unexpanded seeds, with the seeds' own camera frames as videos."""
    from anchordream.stages.write import state_and_action

    videos = reader.read_videos(path)
    return [{"videos": v, "task": t.task, "provenance": {"id": t.id, "seed_episode": t.provenance["episode"]},
             **state_and_action(t, robot)} for t, v in zip(trajectories, videos)]


def synthesize_manifest(tmp_path: Path, root: Path, name: str, seed_params: dict | None = None,
                        output_params: dict | None = None) -> Path:
    """An SO-101 synthesize manifest on the seed dataset ``root``: one identity expansion per seed,
    the tiny model at ``tmp_path / "model"``, a 32 px camera, output under ``tmp_path / "out"``."""
    import yaml

    manifest = {
        "version": 1, "name": name, "task": "pick up the cube",
        "seed": {"reader": "lerobot", "path": str(root), **({"params": seed_params} if seed_params else {})},
        "embodiment": {"name": "so101"},
        "cameras": [{"name": "front", "width": SIZE, "height": SIZE, "fovy": 60, "position": [0.5, 0.3, 0.35],
                     "look_at": [0.15, 0.0, 0.1]}],
        "expand": {"per_seed": 1, "operators": [{"name": "segment"}]},
        "render": {"renderer": "mujoco"},
        "backbone": {"name": "cosmos", "model": str(tmp_path / "model"),
                     "params": {"device": "cpu", "safety_checker": "none"},
                     "generation": {"steps": 1, "guidance": 1.0, "window": 17, "seed": 0}},
        "execution": {"executor": "serial"},
        "output": {"path": str(tmp_path / "out"), **({"params": output_params} if output_params else {})},
    }
    path = tmp_path / "manifest.yaml"
    path.write_text(yaml.safe_dump(manifest, sort_keys=False))
    return path


def written_table(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(f"local/{root.name}", root=root, video_backend="pyav")
    table = ds.hf_dataset.with_format("numpy")
    episode = np.asarray(table["episode_index"])
    return ds, episode, np.asarray(table["observation.state"]), np.asarray(table["action"])


def write_identity(tmp_path, reader, seed: Path, trajectories, **params) -> Path:
    from anchordream.stages.write import robot_type

    writer = anchordream.dataset_writer("lerobot", **params)
    return writer.write(tmp_path / "synthetic", identity_episodes(reader, seed, trajectories),
                        fps=trajectories[0].fps, robot_type=robot_type(trajectories, None), seeds=seed)


def so101_reader():
    r = SO101_RECORDING
    return anchordream.dataset_reader("lerobot", joints=r["joints"], gripper=r["gripper"], max_opening=0.093)


def test_so101_joints_read_in_radians_and_the_gripper_as_an_opening(so101):
    root, states, _ = so101
    trajectories = so101_reader().read(root)
    t = trajectories[1]
    np.testing.assert_allclose(t.joints, np.deg2rad(states[1][:, :5].astype(np.float32)), atol=1e-9)
    np.testing.assert_allclose(t.gripper, states[1][:, 5].astype(np.float32) / 100 * 0.093, atol=1e-9)
    rec = t.recording
    assert rec.robot_type == "so101_follower" and rec.fps == 30 and rec.cameras == {"front": "observation.images.front"}
    assert rec.action_kind == "absolute_joints" and rec.action_lag == 1   # inferred from the data
    assert rec.action_fit["absolute_joints_lag1"] < 1e-6 < rec.action_fit["absolute_joints_lag0"]


def test_so101_seeds_written_back_have_the_recorded_actions_names_and_robot_type(so101, tmp_path):
    root, states, actions = so101
    reader = so101_reader()
    trajectories = reader.read(root)
    out = write_identity(tmp_path, reader, root, trajectories)
    ds, episode, state, action = written_table(out)
    assert ds.meta.robot_type == "so101_follower" and ds.fps == 30
    assert ds.meta.features["action"]["names"] == SO101_NAMES
    assert ds.meta.features["observation.state"]["names"] == SO101_NAMES
    assert set(ds.meta.video_keys) == {"observation.images.front"}
    for i in range(2):
        np.testing.assert_allclose(action[episode == i], actions[i].astype(np.float32), atol=1e-4)
        np.testing.assert_allclose(state[episode == i], states[i].astype(np.float32), atol=1e-4)
    sources = json.loads((out / "meta" / "anchordream_episodes.json").read_text())
    assert sources[1] == {"episode_index": 1, "source": "synthetic", "id": "episode_000001", "seed_episode": 1}


def test_a_dataset_recorded_on_the_so101_is_read_with_no_reader_params(so101, tmp_path):
    """``embodiment: {name: so101}`` and ``seed: {reader: lerobot, path: seed}``: the units, names
    and action kind come from the so101 descriptor's ``recording:``."""
    pytest.importorskip("anchordream_so101")
    from anchordream.config import load_manifest
    from anchordream.stages.context import RunContext
    from anchordream.stages.seeds import read_seeds
    from anchordream.stages.write import robot_type, state_and_action

    if anchordream.embodiment("so101").descriptor.recording is None:
        pytest.skip("the installed so101 embodiment has no recording: key")
    root, states, actions = so101
    (tmp_path / "m.yaml").write_text(textwrap.dedent(f"""
        version: 1
        name: so101-seeds
        seed: {{reader: lerobot, path: {root}}}
        embodiment: {{name: so101}}
        """))
    run = RunContext.from_manifest(load_manifest(tmp_path / "m.yaml"))
    seeds = read_seeds(run)
    assert [t.id for t in seeds] == ["episode_000000", "episode_000001"]
    np.testing.assert_allclose(seeds[0].joints, np.deg2rad(states[0][:, :5].astype(np.float32)), atol=1e-9)
    np.testing.assert_allclose(seeds[0].gripper, states[0][:, 5].astype(np.float32) / 100 * run.embodiment.max_opening,
                               atol=1e-9)
    assert robot_type(seeds, run.embodiment) == "so101_follower"
    assert seeds[0].recording.action_kind == "absolute_joints" and seeds[0].recording.action_lag == 1
    written = state_and_action(seeds[1], run.embodiment)
    assert written["action_names"] == SO101_NAMES and written["action_feature"] == "action"
    np.testing.assert_allclose(written["action"], actions[1].astype(np.float32), atol=1e-4)


def test_manifest_params_override_the_descriptors_recording(so101):
    root, states, _ = so101
    recording = {**SO101_RECORDING, "gripper": {"feature": "gripper.pos", "range": [0, 100], "max_opening": 0.05}}
    reader = anchordream.dataset_reader("lerobot", recording=recording,
                                        gripper={"feature": "gripper.pos", "range": [0, 50]}, max_opening=0.093)
    (t, *_) = reader.read(root, [0])
    np.testing.assert_allclose(t.gripper, states[0][:, 5].astype(np.float32) / 50 * 0.093, atol=1e-9)
    np.testing.assert_allclose(t.joints, np.deg2rad(states[0][:, :5].astype(np.float32)), atol=1e-9)


@pytest.fixture(scope="module")
def piper(tmp_path_factory) -> tuple[Path, list[np.ndarray], list[np.ndarray]]:
    """SDK units: joints in 0.001 degree (whole numbers), gripper in 0.001 mm; the driver's
    actions are the next state with joint_2's and joint_5's signs flipped."""
    rng = np.random.default_rng(1)
    lower, upper = np.array([-150, 0, -170, -100, -70, -120]), np.array([150, 180, 0, 100, 70, 120])
    states, actions = [], []
    for n in (20, 26):
        t = np.linspace(0, 1, n)[:, None]
        mid = (lower + upper) / 2 + rng.uniform(-10, 10, 6)
        joints = np.round((mid + 0.3 * (upper - lower) / 2 * np.sin(2 * np.pi * (t + rng.uniform(0, 1, 6)))) * 1000)
        grip = np.round(35000 + 30000 * np.cos(2 * np.pi * t))
        state = np.concatenate([joints, grip], axis=1)
        action = next_state(state)
        action[:, PIPER_FLIPPED] *= -1
        states.append(state)
        actions.append(action)
    root = record(tmp_path_factory.mktemp("piper") / "seed", robot_type="piper", fps=15, names=PIPER_NAMES,
                  states=states, actions=actions)
    return root, states, actions


PIPER_JOINTS = [{"feature": n, "unit": "millideg"} for n in PIPER_NAMES[:6]]
PIPER_GRIPPER = {"feature": "gripper.pos", "unit": "um"}


@pytest.mark.parametrize("declared", [False, True], ids=["inferred", "declared"])
def test_piper_sdk_units_with_flipped_action_signs_written_back_as_recorded(piper, tmp_path, declared):
    root, states, actions = piper
    params = {"joints": PIPER_JOINTS, "gripper": PIPER_GRIPPER}
    if declared:
        params |= {"action_kind": "absolute_joints",
                   "action_joints": [{**m, "sign": -1 if i in PIPER_FLIPPED else 1} for i, m in enumerate(PIPER_JOINTS)]}
    reader = anchordream.dataset_reader("lerobot", **params)
    trajectories = reader.read(root)
    np.testing.assert_allclose(trajectories[0].joints, np.deg2rad(states[0][:, :6] / 1000), atol=1e-9)
    np.testing.assert_allclose(trajectories[0].gripper, states[0][:, 6] * 1e-6, atol=1e-12)
    rec = trajectories[0].recording
    assert [m.sign for m in rec.action.joint_maps] == [-1 if i in PIPER_FLIPPED else 1 for i in range(6)]
    assert rec.action_kind == "absolute_joints" and rec.action_lag == 1
    assert max(rec.action_fit.values() if declared else [rec.action_fit["absolute_joints_lag1"]]) < 1e-9
    out = write_identity(tmp_path, reader, root, trajectories)
    ds, episode, state, action = written_table(out)
    assert ds.meta.robot_type == "piper" and ds.fps == 15
    for i in range(2):
        np.testing.assert_allclose(action[episode == i], actions[i], atol=1e-4)
        np.testing.assert_allclose(state[episode == i], states[i], atol=1e-4)


def test_include_seeds_writes_the_seeds_then_the_synthetic_episodes_as_one_dataset(so101, tmp_path):
    root, _, actions = so101
    reader = so101_reader()
    trajectories = reader.read(root)
    out = write_identity(tmp_path, reader, root, trajectories, include_seeds=True)
    ds, episode, _, action = written_table(out)
    assert ds.meta.total_episodes == 4 and ds.meta.robot_type == "so101_follower" and ds.fps == 30
    for i, source in enumerate([0, 1, 0, 1]):
        np.testing.assert_allclose(action[episode == i], actions[source].astype(np.float32), atol=1e-4)
    sources = json.loads((out / "meta" / "anchordream_episodes.json").read_text())
    assert [(s["source"], s["seed_episode"]) for s in sources] == [("seed", 0), ("seed", 1), ("synthetic", 0),
                                                                   ("synthetic", 1)]
    last = ds[len(ds) - 1]
    assert tuple(last["observation.images.front"].shape) == (3, SIZE, SIZE) and int(last["episode_index"]) == 3
    assert [p.name for p in tmp_path.iterdir()] == ["synthetic"]


def test_include_seeds_refuses_episodes_without_the_seeds_cameras(so101, tmp_path):
    root, *_ = so101
    reader = so101_reader()
    episodes = identity_episodes(reader, root, reader.read(root))
    for ep in episodes:
        ep["videos"] = {"wrist": ep["videos"]["front"]}
    with pytest.raises(AnchorDreamError, match="render the seed's cameras") as err:
        anchordream.dataset_writer("lerobot", include_seeds=True).write(tmp_path / "out", episodes, 30, seeds=root)
    assert "\n" not in str(err.value) and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("params, message", [
    ({"joints": [{"feature": "shoulder_pan"}]}, (r"'observation.state' has no element 'shoulder_pan'; its elements: "
                                                 r"shoulder_pan.pos, .*; name one of them")),
    ({"joints": [{"feature": "shoulder_pan.pos"}, {"feature": "shoulder_pan.pos"}]}, "maps one element"),
    ({"joints": [{"feature": "shoulder_pan.pos"}], "gripper": {"feature": "gripper.pos", "range": [0, 100]}},
     "no max_opening is known; give the gripper mapping a max_opening"),
])
def test_a_mapping_that_does_not_fit_the_dataset_is_one_line_that_says_what_to_do(so101, params, message):
    root, *_ = so101
    with pytest.raises(AnchorDreamError, match=message) as err:
        anchordream.dataset_reader("lerobot", **params).read(root)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("params, message", [
    ({"joints": [{"feature": "a", "unit": "grad"}]}, r"joints.*unit.*'rad', 'deg' or 'millideg'"),
    ({"gripper": {"feature": "g"}}, "either a range"),
    ({"action_kind": "velocity"}, "action_kind"),
])
def test_unknown_units_and_kinds_are_refused_when_the_manifest_is_validated(params, message):
    from anchordream.plugins import PluginError

    with pytest.raises(PluginError, match=message) as err:
        anchordream.dataset_reader("lerobot", **params)
    assert "\n" not in str(err.value)


def test_writing_with_another_robots_joint_count_is_refused(so101):
    from anchordream.stages.write import state_and_action

    root, *_ = so101
    (t, *_) = so101_reader().read(root, [0])
    with pytest.raises(AnchorDreamError, match="5 joints to write but the recording of 'observation.state' maps 6"):
        state_and_action(t.replace(joints=np.zeros((len(t), 5)))
                         .replace(recording=t.recording.model_copy(update={"state": t.recording.state.model_copy(
                             update={"joints": [0, 1, 2, 3, 4, 5],
                                     "joint_maps": t.recording.state.joint_maps * 2})})), None)


def test_the_recording_is_saved_with_the_trajectory_and_old_files_still_load(so101, tmp_path):
    from safetensors.numpy import save_file

    root, *_ = so101
    (t, *_) = so101_reader().read(root, [0])
    back = Trajectory.load(t.save(tmp_path / "t.safetensors"))
    assert back.recording == t.recording
    old = {k: v for k, v in t.metadata().items() if k != "recording"}
    save_file({"joints": t.joints, "gripper": t.gripper}, str(tmp_path / "old.safetensors"),
              metadata={"anchordream.trajectory": json.dumps(old)})
    assert Trajectory.load(tmp_path / "old.safetensors").recording is None


@pytest.mark.slow
def test_lerobot_train_runs_on_seeds_and_synthetic_episodes_merged(tmp_path):
    """Two optimisation steps of LeRobot's diffusion policy on the CPU (about a minute)."""
    import shutil
    import subprocess
    import sys

    train = Path(sys.executable).with_name("lerobot-train")
    if not train.is_file():
        pytest.skip("lerobot-train is not installed")
    states = so101_states(np.random.default_rng(2))
    seed = record(tmp_path / "seed", robot_type="so101_follower", fps=30, names=SO101_NAMES, size=96,
                  states=states, actions=[next_state(s) for s in states])
    reader = so101_reader()
    out = write_identity(tmp_path, reader, seed, reader.read(seed), include_seeds=True)
    result = subprocess.run(
        [str(train), f"--dataset.repo_id=local/{out.name}", f"--dataset.root={out}", "--policy.type=diffusion",
         "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.pretrained_backbone_weights=null",
         "--policy.horizon=16", "--policy.n_action_steps=8", "--steps=2", "--batch_size=4", "--num_workers=0",
         "--save_checkpoint=false", _no_tracker(), f"--output_dir={tmp_path / 'train'}"],
        check=False, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "End of training" in result.stdout + result.stderr
    shutil.rmtree(tmp_path / "train", ignore_errors=True)


def test_synthesize_on_an_so101_recording_writes_its_names_units_robot_type_and_action(so101, tmp_path):
    """The two-line seed section, the whole pipeline (tiny random model): the synthetic dataset
    is in the recording's space, its action the next state as the seed's is."""
    pytest.importorskip("anchordream_so101")
    pytest.importorskip("anchordream_cosmos")
    from anchordream_cosmos.tiny import build_tiny_model

    from anchordream.cli import main

    root, states, _ = so101
    build_tiny_model(tmp_path / "model")
    manifest = synthesize_manifest(tmp_path, root, "so101-synthesize")
    assert main(["synthesize", str(manifest)]) == 0
    ds, episode, state, action = written_table(tmp_path / "out" / "dataset")
    info = json.loads((tmp_path / "out" / "dataset" / "meta" / "info.json").read_text())
    assert info["robot_type"] == "so101_follower" and info["fps"] == 30
    assert info["features"]["observation.state"]["names"] == SO101_NAMES
    assert info["features"]["action"]["names"] == SO101_NAMES
    for e, seed_state in enumerate(states):    # degrees and 0..100, as recorded
        np.testing.assert_allclose(state[episode == e], seed_state, atol=1e-3)
        np.testing.assert_allclose(action[episode == e], next_state(seed_state), atol=1e-3)


def _no_tracker() -> str:
    """lerobot-train's switch for its experiment tracker: wandb up to 0.6, trackio (on by
    default, an extra package) from 0.7, which no longer knows --wandb.*."""
    from importlib.metadata import version

    major, minor = (int(x) for x in version("lerobot").split(".")[:2])
    return "--trackio.enable=false" if (major, minor) >= (0, 7) else "--wandb.enable=false"


def osc_like(tmp_path) -> tuple[Path, list[np.ndarray]]:
    """An SO-101 recording whose actions are another space's (4 values a frame, as robosuite's
    OSC deltas are 7 beside 8 state values)."""
    states = so101_states(np.random.default_rng(3))
    actions = [np.random.default_rng(4).uniform(-1, 1, (len(s), 4)) for s in states]
    root = record(tmp_path / "seed", robot_type="so101_follower", fps=30, names=SO101_NAMES, states=states,
                  actions=actions, action_names=["dx", "dy", "dz", "grip"])
    return root, states


def test_include_seeds_copying_another_action_space_is_refused_with_the_rewrite_named(tmp_path):
    root, _ = osc_like(tmp_path)
    r = SO101_RECORDING
    reader = anchordream.dataset_reader("lerobot", joints=r["joints"], gripper=r["gripper"], max_opening=0.093,
                                        actions=False)
    episodes = identity_episodes(reader, root, reader.read(root))
    with pytest.raises(AnchorDreamError, match="rewrite_seeds: true") as err:
        anchordream.dataset_writer("lerobot", include_seeds=True).write(tmp_path / "out", episodes, 30, seeds=root)
    assert "\n" not in str(err.value) and not (tmp_path / "out").exists()


def test_rewritten_seeds_join_the_synthetic_episodes_in_their_action_space(tmp_path, capfd):
    """The seeds' recorded actions are another space; read with actions: false, the pipeline
    writes seeds and synthetic episodes alike with the next state as the action (absolute joint
    targets), the seeds' own recorded frames as their videos."""
    pytest.importorskip("anchordream_so101")
    pytest.importorskip("anchordream_cosmos")
    from anchordream_cosmos.tiny import build_tiny_model

    from anchordream.cli import main

    root, states = osc_like(tmp_path)
    build_tiny_model(tmp_path / "model")
    manifest = synthesize_manifest(tmp_path, root, "so101-rewrite-seeds",
                                   seed_params={"actions": False, "cameras": {"front": "observation.images.front"}},
                                   output_params={"include_seeds": True, "rewrite_seeds": True})
    assert main(["synthesize", str(manifest)]) == 0
    assert "Map:" not in capfd.readouterr().err   # no Hugging Face progress bar per saved episode
    out = tmp_path / "out" / "dataset"
    ds, episode, state, action = written_table(out)
    assert ds.meta.total_episodes == 4 and ds.meta.features["action"]["names"] == SO101_NAMES
    for e, source in enumerate([0, 1, 0, 1]):
        np.testing.assert_allclose(state[episode == e], states[source], atol=1e-3)
        np.testing.assert_allclose(action[episode == e], next_state(states[source]), atol=1e-3)
    sources = json.loads((out / "meta" / "anchordream_episodes.json").read_text())
    assert [s["source"] for s in sources] == ["seed", "seed", "synthetic", "synthetic"]
    assert [s["dataset_episode"] for s in sources[:2]] == [0, 1]
    recorded = anchordream.dataset_reader("lerobot", joints=SO101_RECORDING["joints"],
                                          gripper=SO101_RECORDING["gripper"], actions=False).read_videos(root)
    ours = anchordream.dataset_reader("lerobot", joints=SO101_RECORDING["joints"],
                                      gripper=SO101_RECORDING["gripper"]).read_videos(out, [0, 1])
    for seed, written in zip(recorded, ours):   # the seeds' own frames, through one more encode
        diff = np.abs(seed["front"].astype(int) - written["front"].astype(int)).mean()
        assert diff < 6, diff
