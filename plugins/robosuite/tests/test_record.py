"""Scripted seeds: robomimic's HDF5 layout and a LeRobot v3 dataset, both read by our readers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from anchordream.errors import AnchorDreamError


def test_scripted_policy_succeeds_and_writes_robomimics_layout(lift):
    import h5py

    out, summary = lift
    assert summary["recorded"] == 2 and summary["success_rate"] == 1.0
    assert json.loads((out / "record.json").read_text())["recorded"] == 2
    with h5py.File(out / "Lift.hdf5", "r") as f:
        args = json.loads(f["data"].attrs["env_args"])
        assert args["env_name"] == "Lift" and args["type"] == 1
        assert args["env_kwargs"]["camera_names"] == ["agentview", "robot0_eye_in_hand"]
        demo = f["data/demo_0"]
        n = demo.attrs["num_samples"]
        assert demo["actions"].shape == (n, 7) and demo["states"].shape[0] == n
        assert demo["obs/robot0_joint_pos"].shape == (n, 7) and demo["obs/robot0_gripper_qpos"].shape == (n, 2)
        assert demo["obs/agentview_image"].shape == (n, 64, 64, 3)
        assert demo["obs/cube_pos"].shape == (n, 3) and demo["dones"][-1] == 1
        assert f["data"].attrs["total"] == sum(f["data"][d].attrs["num_samples"] for d in f["data"])


def test_our_readers_read_both_datasets_alike(lift):
    from anchordream.plugins import get_manager

    out, _ = lift
    manager = get_manager()
    hdf5 = manager.create("dataset_reader", "robomimic").read(out / "Lift.hdf5")
    reader = manager.create("dataset_reader", "lerobot",
                            cameras={"agentview": "observation.images.agentview",
                                     "robot0_eye_in_hand": "observation.images.robot0_eye_in_hand"})
    lerobot = reader.read(out / "lerobot")
    assert [len(t) for t in hdf5] == [len(t) for t in lerobot]
    for a, b in zip(hdf5, lerobot):
        assert np.allclose(a.joints, b.joints, atol=1e-6) and np.allclose(a.gripper, b.gripper, atol=1e-6)
        # fingers open (8 cm) at the start, closed on the 4 cm cube after the grasp
        assert a.gripper[0] == pytest.approx(0.08, abs=3e-3) and a.gripper.min() < 0.05
        assert b.embodiment == "panda" and b.task == "lift the red cube" and b.fps == 20
    videos = reader.read_videos(out / "lerobot", [1])
    assert {k: v.shape for k, v in videos[0].items()} == {
        "agentview": (len(lerobot[1]), 64, 64, 3), "robot0_eye_in_hand": (len(lerobot[1]), 64, 64, 3)}
    assert videos[0]["agentview"].std() > 10   # a scene, not a blank frame


def test_unknown_task_is_a_one_line_error(tmp_path, capsys):
    from anchordream_robosuite.record import main, record

    with pytest.raises(AnchorDreamError, match="choose one of Lift, Stack, PickPlaceCan"):
        record("Door", tmp_path)
    assert main(["Door", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: unknown robosuite task 'Door'") and "\n" not in err


def test_video_option_parses_and_an_unencodable_one_is_refused_before_anything_is_written(tmp_path, capsys):
    import argparse

    from anchordream_robosuite.encoding import video_encoding
    from anchordream_robosuite.record import main

    assert video_encoding("h264:yuv444p:10") == {"codec": "h264", "pix_fmt": "yuv444p", "crf": 10}
    assert video_encoding("hevc") == {"codec": "hevc"}
    for bad in ("h264:yuv444p:ten", "h264::10", "a:b:1:2"):
        with pytest.raises(argparse.ArgumentTypeError):
            video_encoding(bad)
    out = tmp_path / "seeds"
    assert main(["Lift", str(out), "--episodes", "1", "--video", "libsvtav1:yuv444p"]) == 2
    err = capsys.readouterr().err.strip()
    assert "SVT-AV1 encodes yuv420p" in err and "codec: h264 with pix_fmt: yuv444p" in err and "\n" not in err
    assert not out.exists()


def test_the_recorder_writes_its_lerobot_videos_in_the_encoding_asked_for(tmp_path):
    from anchordream_robosuite.record import record

    out = tmp_path / "seeds"
    record("Lift", out, episodes=1, cameras=["agentview"], width=32, height=32, every=4,
           video={"codec": "h264", "pix_fmt": "yuv444p", "crf": 10}, log=lambda *_: None)
    info = json.loads((out / "lerobot" / "meta" / "info.json").read_text())["features"]["observation.images.agentview"]
    assert (info["info"]["video.codec"], info["info"]["video.pix_fmt"]) == ("h264", "yuv444p")
