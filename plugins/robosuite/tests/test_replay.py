"""The truth of trajectories: replayed in the task, recorded frame for frame, checked against
robosuite's own recording, our renderer and the calibrated camera."""

from __future__ import annotations

import json

import numpy as np
import pytest

CAMERA = "agentview"


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)) ** 2)
    return float(10 * np.log10(255.0 ** 2 / mse))


def video_reader():
    from anchordream.plugins import get_manager

    return get_manager().create("dataset_reader", "lerobot", cameras={CAMERA: f"observation.images.{CAMERA}"})


@pytest.fixture(scope="module")
def run(lift, tmp_path_factory, expand_demo_0):
    """An AnchorDream run's output folder holding, as accepted trajectories, one expansion of
    demo_0 (its cube moved) and the seed's own trajectory as the lerobot reader reads it
    (id ``episode_000000``)."""
    out, _ = lift
    tmp_path = tmp_path_factory.mktemp("replay")
    report = expand_demo_0(out / "Lift.hdf5", tmp_path / "run", per_seed=1)
    assert report["accepted"] == 1, report["rejected"]
    seed = video_reader().read(out / "lerobot")[0]
    seed.save(tmp_path / "run" / "trajectories" / f"{seed.id}.safetensors")
    return tmp_path / "run"


@pytest.fixture(scope="module")
def truth(lift, run, tmp_path_factory):
    """What the CLI wrote for ``run``: (output folder, index, {trajectory id: episode as
    read_truth reads it})."""
    from anchordream_robosuite.replay import main, read_truth

    out, _ = lift
    dest = tmp_path_factory.mktemp("truth") / "truth"
    assert main(["Lift", str(out), str(run), str(dest), "--cameras", CAMERA, "--width", "64", "--height", "64"]) == 0
    index = json.loads((dest / "index.json").read_text())
    return dest, index, {e["id"]: e for e in read_truth(dest)}


def test_a_seeds_own_trajectory_replays_to_the_recorders_video(lift, truth):
    out, _ = lift
    dest, _, episodes = truth
    seed = episodes["episode_000000"]
    assert seed["seed_id"] == "episode_000000" and seed["moved"] == {} and seed["success"]
    reader = video_reader()
    ours = seed["frames"]
    recorded = reader.read_videos(out / "lerobot", [0, 1])
    theirs, other = recorded[0][CAMERA], recorded[1][CAMERA]
    assert ours.shape == theirs.shape
    # frame 0 is the seed's first state restored: the same image, up to the two videos' coding;
    # the other seed's differs (its cube elsewhere, the arm's initial noise); 38 to 41 dB
    # against 21 to 27 dB, measured over seven recordings
    first = psnr(ours[0], theirs[0])
    assert first > 35 and first > psnr(ours[0], other[0]) + 6, first
    # the replay leads each target by the joint controller's lag (2 / sqrt(kp) = 0.16 s at kp
    # 150), so frame for frame the arm is where the recording has it; without the lead it was
    # three frames behind (21.9 to 23.4 dB frame for frame, 29.1 to 30.4 dB three frames later)
    whole, late = psnr(ours, theirs), psnr(ours[3:], theirs[:-3])
    assert whole > 26 and whole > late + 4, (whole, late)   # 29.2 dB against 21.3 measured
    sim = reader.read(dest / "lerobot")[seed["episode_index"]]
    error = np.abs(sim.joints - reader.read(out / "lerobot")[0].joints)
    # rad: RMS 0.005, worst 0.032 measured (0.019 to 0.037 RMS, 0.25 worst without the lead)
    assert np.sqrt(np.mean(error ** 2)) < 0.015 and error.max() < 0.08, error.max()


def test_labels_are_the_robot_and_the_moved_cube_where_the_camera_puts_them(lift, truth):
    import anchordream
    from anchordream.camera import CameraSpec, load_calibration
    from anchordream_robosuite.masks import iou

    dest, index, episodes = truth
    assert index["labels"] == {"nothing": 0, "robot": 1, "object0": 2} and index["objects"] == {"object0": "cube"}
    assert index["cameras"] == {CAMERA: {"width": 64, "height": 64}} and index["fps"] == 20
    calib = load_calibration(dest / "cameras" / f"{CAMERA}.yaml")
    camera = CameraSpec(CAMERA, 64, 64, calib["K"], calib["T_parent_camera"])
    seed, moved = episodes["episode_000000"], next(e for e in episodes.values() if e["moved"])
    offset = np.asarray(moved["moved"]["object0"])
    assert np.linalg.norm(offset) > 0.01, offset   # far enough to see at 64 px
    assert seed["cube_label"] == 2
    sim = video_reader().read(dest / "lerobot")

    # label 1 is robosuite's robot (robot0_* and gripper0_* geoms): our Panda drawn at the
    # states the truth recorded, from the calibrated camera, covers the same pixels, frame for
    # frame (0.95 to 0.99 measured at 64 px)
    with anchordream.renderer("mujoco", anchordream.embodiment("panda")) as renderer:
        for entry in (seed, moved):
            traj = sim[entry["episode_index"]]
            frames = list(range(0, len(traj), 10))
            ours = renderer.render(traj.joints[frames], [camera], gripper=traj.gripper[frames])[CAMERA].mask
            scores = [iou(entry["labels"][f] == 1, mine) for f, mine in zip(frames, ours)]
            assert min(scores) > 0.9, (entry["id"], np.round(scores, 3))

    # the cube, moved by the expansion, lies where the camera projects its moved position
    # (its label's centroid moved by 2.7 px, 0.02 to 0.4 px from the projection, measured over
    # seven recordings)
    p_seed, p_moved = seed["cube_positions"][0], moved["cube_positions"][0]
    assert np.allclose(p_moved[:2] - p_seed[:2], offset, atol=2e-3)
    centroids = [np.argwhere(e["labels"][0] == 2).mean(0)[::-1] for e in (seed, moved)]   # (u, v)
    uv, _ = camera.project(np.stack([p_seed, p_seed + np.r_[offset, 0.0]]))
    expected, measured = uv[1] - uv[0], centroids[1] - centroids[0]
    assert np.linalg.norm(expected) > 2 and np.linalg.norm(measured - expected) < 1.0, (expected, measured)
    # and per frame: the truth's success flag rises once the cube is lifted
    flags = moved["frame_success"]
    assert flags.shape == (moved["length"],) and not flags[0] and moved["success"] == flags.any()


def test_the_cli_writes_a_dataset_the_lerobot_reader_reads(truth, run):
    from safetensors.numpy import load_file

    from anchordream.trajectory import load_trajectories

    dest, index, _ = truth
    assert sorted(p.name for p in dest.iterdir()) == ["cameras", "index.json", "lerobot", "truth"]
    assert sorted(p.name for p in (dest / "cameras").iterdir()) == [f"{CAMERA}.yaml"]
    trajectories = {t.id: t for t in load_trajectories(run / "trajectories")}
    assert sorted(e["id"] for e in index["episodes"]) == sorted(trajectories)
    read = video_reader().read(dest / "lerobot")
    videos = video_reader().read_videos(dest / "lerobot")
    for entry in index["episodes"]:
        i = entry["episode_index"]
        n = len(trajectories[entry["id"]])
        assert entry["length"] == n and len(read[i]) == n and videos[i][CAMERA].shape == (n, 64, 64, 3)
        assert read[i].task == "lift the red cube" and entry["seed_demo"] == "demo_0"
        arrays = load_file(str(dest / "truth" / f"episode_{i:06d}.safetensors"))
        assert {k: v.shape for k, v in arrays.items()} == {
            f"labels.{CAMERA}": (n, 64, 64), "position.object0": (n, 3), "success": (n,)}


@pytest.mark.parametrize("case", ["unknown task", "missing seed folder", "seed not in the file", "unencodable video"])
def test_bad_input_is_a_one_line_error_and_writes_nothing(lift, run, tmp_path, capsys, case):
    from anchordream.trajectory import Trajectory
    from anchordream_robosuite.replay import main

    out, _ = lift
    task, seeds, source = "Lift", out, run
    if case == "unknown task":
        task = "Door"
    elif case == "missing seed folder":
        seeds = tmp_path / "nowhere"
    else:
        source = tmp_path / "run"
        Trajectory(np.zeros((3, 7)), np.full(3, 0.08), 20, "panda", id="stray",
                   provenance={"seed_id": "demo_9"}).save(source / "trajectories" / "stray.safetensors")
    dest = tmp_path / "out" / "truth"
    video = ["--video", "libsvtav1:yuv444p"] if case == "unencodable video" else []
    assert main([task, str(seeds), str(source), str(dest), "--width", "64", "--height", "64", *video]) == 2
    err = capsys.readouterr().err.strip()
    expected = {"unknown task": "unknown robosuite task 'Door'", "missing seed folder": "seed folder",
                "seed not in the file": "seed 'demo_9', which is not in the seed file",
                "unencodable video": "SVT-AV1 encodes yuv420p"}[case]
    assert err.startswith("error: ") and expected in err and "\n" not in err
    assert not dest.exists() and not (dest.parent.exists() and any(dest.parent.iterdir()))


def test_an_interrupted_replay_leaves_no_output(lift, tmp_path):
    from anchordream.plugins import get_manager
    from anchordream_robosuite.replay import replay

    out, _ = lift
    seed = get_manager().create("dataset_reader", "robomimic").read(out / "Lift.hdf5")[0]
    short = seed.replace(joints=seed.joints[:8], gripper=seed.gripper[:8])

    def interrupt(_):
        raise KeyboardInterrupt

    dest = tmp_path / "truth"
    with pytest.raises(KeyboardInterrupt):
        replay("Lift", out / "Lift.hdf5", [short, short], {}, dest, width=64, height=64, log=interrupt)
    assert list(tmp_path.iterdir()) == []


def test_the_replay_writes_its_truth_videos_in_the_encoding_asked_for(lift, tmp_path):
    from anchordream.plugins import get_manager
    from anchordream_robosuite.replay import replay

    out, _ = lift
    seed = get_manager().create("dataset_reader", "robomimic").read(out / "Lift.hdf5")[0]
    short = seed.replace(joints=seed.joints[:8], gripper=seed.gripper[:8])
    video = {"codec": "h264", "pix_fmt": "yuv444p", "crf": 10}
    index = replay("Lift", out / "Lift.hdf5", [short], {}, tmp_path / "truth", width=32, height=32, video=video,
                   log=lambda *_: None)
    info = json.loads((tmp_path / "truth" / "lerobot" / "meta" / "info.json").read_text())
    feature = info["features"][f"observation.images.{CAMERA}"]["info"]
    assert index["video"] == video and (feature["video.codec"], feature["video.pix_fmt"]) == ("h264", "yuv444p")
