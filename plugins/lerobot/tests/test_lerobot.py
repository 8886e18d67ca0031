"""The lerobot reader and writer on real local LeRobot v3 datasets (through LeRobotDataset)."""

from __future__ import annotations

import importlib
import json
import shutil
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import anchordream
from anchordream.demo.seed_demos import TASK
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


def _small_red_cube(n: int = 6) -> np.ndarray:
    """A grey 96x96 scene with a 3x3 red patch at a few places: what chroma subsampling smears."""
    frames = np.full((n, 96, 96, 3), 150, np.uint8)
    for t in range(n):
        frames[t, 40 + t:43 + t, 30 + 2 * t:33 + 2 * t] = (190, 60, 55)
    return frames


def test_the_video_encoding_is_chosen_and_full_resolution_colour_keeps_a_small_red_patch(tmp_path):
    from anchordream_lerobot.reader import LeRobotReader

    frames = _small_red_cube()
    episode = [{"videos": {"front": frames}, "state": np.zeros((len(frames), 7)), "action": np.zeros((len(frames), 7)),
                "task": "t"}]
    errors = {}
    for name, params in {"default": {}, "h264_444": {"video": {"codec": "h264", "pix_fmt": "yuv444p", "crf": 10}}}.items():
        out = anchordream.dataset_writer("lerobot", **params).write(tmp_path / name, episode, fps=5)
        info = json.loads((out / "meta" / "info.json").read_text())["features"]["observation.images.front"]["info"]
        assert (info["video.codec"], info["video.pix_fmt"]) == (("av1", "yuv420p") if name == "default"
                                                              else ("h264", "yuv444p"))
        [video] = LeRobotReader(cameras={"front": "observation.images.front"}).read_videos(out, [0])
        patch = np.stack([video["front"][t, 40 + t:43 + t, 30 + 2 * t:33 + 2 * t] for t in range(len(frames))])
        errors[name] = float(np.abs(patch.astype(int) - (190, 60, 55)).mean())
    assert errors["h264_444"] < 3 and errors["default"] > 2 * errors["h264_444"], errors


@pytest.mark.parametrize("video, message", [
    ({"codec": "libsvtav1", "pix_fmt": "yuv444p"}, "SVT-AV1 encodes yuv420p or yuv420p10le only"),
    ({"codec": "h264", "crf": 60}, "crf goes up to 51"),
    ({"codec": "vp9"}, "codec"),
])
def test_an_unencodable_video_setting_is_refused_by_the_manifest(video, message):
    from anchordream_lerobot.features import WriterParams
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match=message):
        WriterParams.model_validate({"video": video})


def test_a_video_setting_with_copied_seeds_is_refused_before_writing(tmp_path, seed_dir):
    with pytest.raises(AnchorDreamError, match="rewrite_seeds: true"):
        anchordream.dataset_writer("lerobot", include_seeds=True, video={"codec": "h264", "pix_fmt": "yuv444p"}).write(
            tmp_path / "out", _episodes(["t"]), fps=10, seeds=seed_dir)
    assert not (tmp_path / "out").exists()


def _episodes(tasks: list[str], n: int = 4) -> list[dict]:
    rng = np.random.default_rng(1)
    return [{"videos": {"front": rng.integers(0, 255, (n, 32, 32, 3), dtype=np.uint8)},
             "state": rng.normal(size=(n, 7)), "action": rng.normal(size=(n, 7)), "task": task}
            for task in tasks]


def test_writer_records_robot_type_and_each_episodes_task_as_lerobot_does(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    tasks = ["stack the cubes", "open the drawer", "stack the cubes"]
    out = anchordream.dataset_writer("lerobot").write(tmp_path / "synthetic", _episodes(tasks), fps=10,
                                                      robot_type="piper")
    assert json.loads((out / "meta" / "info.json").read_text())["robot_type"] == "piper"
    ds = LeRobotDataset("local/synthetic", root=out, video_backend="pyav")
    assert ds.meta.robot_type == "piper"
    assert sorted(ds.meta.tasks.index) == sorted(set(tasks))
    assert [ds.meta.episodes[i]["tasks"] for i in range(3)] == [[t] for t in tasks]
    assert [ds[i * 4 + 3]["task"] for i in range(3)] == tasks


def test_the_writers_robot_type_param_overrides_the_one_write_is_given(tmp_path):
    out = anchordream.dataset_writer("lerobot", robot_type="piper_v2").write(
        tmp_path / "synthetic", _episodes(["t"]), fps=10, robot_type="piper")
    assert json.loads((out / "meta" / "info.json").read_text())["robot_type"] == "piper_v2"


def test_seed_demos_carry_robot_type_and_task(seed_dir):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    assert json.loads((seed_dir / "meta" / "info.json").read_text())["robot_type"] == "piper"
    ds = LeRobotDataset("local/piper", root=seed_dir, video_backend="pyav")
    assert [ds.meta.episodes[i]["tasks"] for i in range(2)] == [[TASK]] * 2
    assert ds.meta.features["observation.images.top"]["dtype"] == "video"


def test_writing_datasets_and_videos_prints_nothing(tmp_path, capfd):
    from anchordream.video import write_video

    frames = _episodes(["t"], n=6)[0]["videos"]["front"]
    anchordream.dataset_writer("lerobot").write(tmp_path / "synthetic", _episodes(["a", "b", "c"]), fps=10)
    write_video(tmp_path / "after.mp4", frames, 10)
    assert capfd.readouterr().err == ""


@pytest.fixture
def video_backend():
    """The decoder choice, its cached answer forgotten before and after the test."""
    from anchordream_lerobot.decoding import video_backend

    video_backend.cache_clear()
    yield video_backend
    video_backend.cache_clear()


def _fail_to_import(monkeypatch, *modules):
    """Importing ``modules`` fails, torchcodec the way it does where FFmpeg's libraries are missing."""
    real = importlib.import_module

    def import_module(name, *args):
        if name in modules:
            error = RuntimeError if name.startswith("torchcodec") else ImportError
            raise error(f"Could not load {name}: libavutil.so.59: cannot open shared object file")
        return real(name, *args)

    monkeypatch.setattr(importlib, "import_module", import_module)


def _torchcodec_found_ffmpeg(monkeypatch, major):
    """torchcodec imports; its core found FFmpeg ``major`` (None: it found none, as 0.17 says it)."""
    core = types.ModuleType("torchcodec._core")
    core.ffmpeg_major_version = major
    monkeypatch.setitem(sys.modules, "torchcodec.decoders", types.ModuleType("torchcodec.decoders"))
    monkeypatch.setitem(sys.modules, "torchcodec._core", core)


def test_torchcodec_decodes_where_it_loads(video_backend, monkeypatch):
    _torchcodec_found_ffmpeg(monkeypatch, 5)
    assert video_backend() == "torchcodec"


def test_a_torchcodec_that_imports_without_ffmpeg_is_not_chosen(video_backend, monkeypatch):
    # torchcodec 0.17 imports where FFmpeg's libraries are missing and decodes nothing
    _torchcodec_found_ffmpeg(monkeypatch, None)
    assert video_backend() == "pyav"


def test_without_ffmpeg_libraries_datasets_decode_with_pyav_quietly(video_backend, monkeypatch, seed_dir, capfd):
    from anchordream_lerobot.reader import open_dataset

    _fail_to_import(monkeypatch, "torchcodec.decoders")
    assert video_backend() == "pyav"
    frame = open_dataset(seed_dir, None)[3]
    assert tuple(frame["observation.images.top"].shape) == (3, 32, 32)
    assert capfd.readouterr().err == ""


def test_with_no_decoder_at_all_the_error_says_what_to_install(video_backend, monkeypatch):
    _fail_to_import(monkeypatch, "torchcodec.decoders", "av")
    with pytest.raises(AnchorDreamError, match=r"pip install av.*apt install ffmpeg") as err:
        video_backend()
    assert "\n" not in str(err.value)


def test_writer_refuses_mismatched_streams_and_leaves_nothing(tmp_path):
    bad = [{"state": np.zeros((4, 7)), "action": np.zeros((3, 7)), "task": "t"}]
    with pytest.raises(AnchorDreamError, match="4 states but"):
        anchordream.dataset_writer("lerobot").write(tmp_path / "synthetic", bad, fps=10)
    assert list(tmp_path.iterdir()) == []


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])


def _widen_state(folder):
    info = json.loads((folder / "meta" / "info.json").read_text())
    info["features"]["observation.state"]["shape"] = [8]
    (folder / "meta" / "info.json").write_text(json.dumps(info))


@pytest.mark.parametrize("damage, message", [
    (lambda f: _truncate(f / "data" / "chunk-000" / "file-000.parquet"),
     r"data/chunk-000/file-000.parquet is damaged or incomplete \(.*\); copy the dataset again"),
    (lambda f: _truncate(f / "meta" / "episodes" / "chunk-000" / "file-000.parquet"),
     r"meta/episodes/chunk-000/file-000.parquet is damaged or incomplete"),
    (_widen_state, (r"file-000.parquet holds 7 values per frame in 'observation.state' but meta/info.json "
                    r"gives shape \[8\]; make features.observation.state.shape \[7\]")),
    (lambda f: (f / "meta" / "info.json").write_text("{"), r"meta/info.json is not valid JSON"),
])
def test_a_damaged_dataset_is_one_named_error(seed_dir, tmp_path, capfd, damage, message):
    folder = shutil.copytree(seed_dir, tmp_path / "seed")
    damage(folder)
    reader = anchordream.dataset_reader("lerobot", cameras={"top": "observation.images.top"})
    for read in (reader.read, reader.read_videos):
        with pytest.raises(AnchorDreamError, match=message) as err:
            read(folder)
        assert "\n" not in str(err.value)
    assert capfd.readouterr().err == ""   # nor datasets' own log lines


def test_writing_a_dataset_leaves_the_process_scheduling_as_it_was(tmp_path):
    """SVT-AV1 (LeRobot's encoder) switches a root process to SCHED_FIFO 99 when it opens an
    encoder; the writer puts every thread's policy back after each episode. (Another test's
    dataset, written with LeRobot directly, may have left this worker real-time: it starts
    from the normal policy.)"""
    import os

    from anchordream_lerobot.scheduling import REALTIME, _threads, leave_realtime

    if not hasattr(os, "sched_getscheduler"):
        pytest.skip("no POSIX scheduling calls here")

    def policies() -> dict[int, int]:
        out = {}
        for tid in _threads():
            try:
                out[tid] = os.sched_getscheduler(tid)
            except OSError:   # a thread that ended meanwhile
                pass
        return out

    leave_realtime()
    frames = np.zeros((4, 32, 32, 3), np.uint8)
    episodes = [{"videos": {"front": frames}, "state": np.zeros((4, 2)), "action": np.zeros((4, 2)), "task": "t"}
                for _ in range(2)]
    anchordream.dataset_writer("lerobot").write(tmp_path / "ds", episodes, 5)
    after = policies()
    assert not [tid for tid, policy in after.items() if policy in REALTIME], after
