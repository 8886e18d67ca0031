"""The lerobot reader and writer on real local LeRobot v3 datasets (through LeRobotDataset)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import anchordream
from anchordream.errors import AnchorDreamError

pytest.importorskip("lerobot")


@pytest.fixture(scope="module")
def seed_dir(tmp_path_factory) -> Path:
    from anchordream.demo.seed_demos import make_seed_data

    return make_seed_data(tmp_path_factory.mktemp("seed") / "piper", episodes=2, seed=4, fps=10,
                                 image_size=32)


def test_reader_maps_joints_gripper_and_cameras(seed_dir):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    reader = anchordream.dataset_reader("lerobot", cameras={"top": "observation.images.top"})
    trajectories = reader.read(seed_dir)
    assert [t.id for t in trajectories] == ["episode_000000", "episode_000001"]
    table = LeRobotDataset("local/piper", root=seed_dir, video_backend="pyav").hf_dataset.with_format("numpy")
    state = np.asarray(table["observation.state"])[np.asarray(table["episode_index"]) == 1]
    t = trajectories[1]
    assert np.allclose(t.joints, state[:, :6]) and np.allclose(t.gripper, state[:, 6])
    assert t.fps == 10 and t.task.startswith("pick up the cube") and t.provenance["episode"] == 1
    assert t.gripper.max() == pytest.approx(0.07, abs=1e-6) and t.gripper.min() == pytest.approx(0.04, abs=1e-6)


@pytest.mark.parametrize("params, missing", [({"gripper": "observation.gripper"}, "observation.gripper"),
                                             ({"cameras": {"wrist": "observation.images.wrist"}},
                                              "observation.images.wrist")])
def test_a_mapped_feature_that_is_missing_lists_the_features(seed_dir, params, missing):
    with pytest.raises(AnchorDreamError) as err:
        anchordream.dataset_reader("lerobot", **params).read(seed_dir)
    text = str(err.value)
    assert f"no feature {missing!r}" in text
    assert "observation.state, action, observation.images.top" in text


def test_not_a_dataset_folder(tmp_path):
    with pytest.raises(AnchorDreamError, match="not a LeRobot v3 dataset"):
        anchordream.dataset_reader("lerobot").read(tmp_path)


def test_writer_writes_a_dataset_lerobot_reads_back(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    rng = np.random.default_rng(0)
    episodes = [{"videos": {"front": rng.integers(0, 255, (n, 32, 48, 3), dtype=np.uint8)},
                 "state": rng.normal(size=(n, 7)), "action": rng.normal(size=(n, 7)),
                 "task": f"task {i}"} for i, n in enumerate([5, 7])]
    out = anchordream.dataset_writer("lerobot", robot_type="piper").write(tmp_path / "synthetic", episodes, fps=10)
    ds = LeRobotDataset("local/synthetic", root=out, video_backend="pyav")
    assert ds.meta.total_episodes == 2 and ds.meta.total_frames == 12 and ds.fps == 10
    assert ds.meta.robot_type == "piper"
    assert set(ds.meta.features) >= {"observation.state", "action", "observation.images.front"}
    table = ds.hf_dataset.with_format("numpy")
    assert np.allclose(np.asarray(table["action"])[5:], episodes[1]["action"], atol=1e-6)
    frame = ds[6]
    assert tuple(frame["observation.images.front"].shape) == (3, 32, 48)
    assert frame["task"] == "task 1"
    assert not any(p.name.endswith(".tmp") for p in tmp_path.iterdir())


def test_writer_refuses_mismatched_streams_and_leaves_nothing(tmp_path):
    bad = [{"state": np.zeros((4, 7)), "action": np.zeros((3, 7)), "task": "t"}]
    with pytest.raises(AnchorDreamError, match="4 states but"):
        anchordream.dataset_writer("lerobot").write(tmp_path / "synthetic", bad, fps=10)
    assert list(tmp_path.iterdir()) == []
