"""benchmarks/policy.py end to end in its reduced configuration: the plumbing, not the figures.

One seed demo, one expansion, a tiny random video model, two training steps per row and one
two-second rollout, so its success rates mean nothing; what it checks is that every row's
dataset comes out of the project's own stages in one action space (the next frame's joints and
gripper, never robosuite's recorded OSC deltas), that each row's policy is trained by
lerobot-train and rolled out in robosuite, that the table is written, and that a second run
keeps what the first finished instead of doing it again.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("anchordream_cosmos", reason="the cosmos plugin is not installed")
pytest.importorskip("lerobot", reason="LeRobot is not installed")
# its own unit of work: it records its own seeds, so it need not wait for robosuite's group
pytestmark = pytest.mark.xdist_group("policy")

SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "policy.py"
ROWS = ("seeds", "truth", "synthetic", "hybrid", "true_cube", "more_seeds")


def _run(out: Path, *more: str) -> subprocess.CompletedProcess:
    if not Path(sys.executable).with_name("lerobot-train").is_file():
        pytest.skip("lerobot-train is not installed")
    return subprocess.run([sys.executable, str(SCRIPT), "--reduced", "--out", str(out), *more], capture_output=True,
                          text=True, timeout=900, env={**os.environ, "ANCHORDREAM_PROGRESS": "0"})


def _table(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(f"local/{root.name}", root=root, video_backend="pyav")
    t = ds.hf_dataset.with_format("numpy")
    return ds, np.asarray(t["episode_index"]), np.asarray(t["observation.state"]), np.asarray(t["action"])


def test_the_reduced_policy_benchmark_trains_and_rolls_out_every_row_in_one_action_space(tmp_path):
    out = tmp_path / "policy"
    done = _run(out)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    rows = results["rows"]
    assert list(rows) == list(ROWS)
    assert {r: rows[r]["episodes"] for r in ROWS} == {"seeds": 1, "truth": 2, "synthetic": 2, "hybrid": 2,
                                                        "true_cube": 2, "more_seeds": 2}
    for row in ROWS:
        r = rows[row]
        assert r["n"] == 1 and r["success"] in (0, 1) and r["steps"] == 2 and 0 <= r["low"] <= r["high"] <= 1
        assert r["per_seed"] == {"0": {"success": r["success"], "n": 1}}
        assert len(r["videos"]) == 1 and Path(r["videos"][0]).is_file()
        trained = out / "policies" / row / "seed-0" / "train" / "checkpoints" / "000002" / "pretrained_model"
        assert json.loads((trained / "train_config.json").read_text())["seed"] == 0
    # one action space: the seed episodes' action is their own next state in every row, as
    # the synthetic episodes' is; the truth's is the trajectory's next frame (what the replay
    # steered to), within the joint controller's tracking of the state it reached
    names = None
    for row in ROWS:
        ds, episode, state, action = _table(Path(rows[row]["dataset"]))
        assert ds.fps == 5 and tuple(ds.meta.features["action"]["shape"]) == (8,)
        names = names or ds.meta.features["action"]["names"]
        assert ds.meta.features["action"]["names"] == names == ds.meta.features["observation.state"]["names"]
        for e in np.unique(episode):
            s, a = state[episode == e], action[episode == e]
            tolerance = 0.1 if row in ("truth", "hybrid", "true_cube") and e >= 1 else 1e-5
            assert np.abs(a[:-1] - s[1:]).max() < tolerance, (row, e)
    sources = json.loads((Path(rows["synthetic"]["dataset"]) / "meta" / "anchordream_episodes.json").read_text())
    assert [s["source"] for s in sources] == ["seed", "synthetic"]
    report = (out / "report.md").read_text()
    assert "| row | episodes (frames) | success | Wilson 95% |" in report and "## Goals" in report
    assert "| truth vs seeds |" in report and set(results["paired"]) >= {"truth vs seeds", "synthetic vs truth"}
    # the synthetic episodes measured against the truth replay of the same trajectory; the truth
    # itself through the colour detector is off by the detector's own error only
    quality = results["synthetic_vs_truth"]
    assert quality["episodes"] == 1 and quality["truth"]["found"] > 0.9
    assert max(quality["truth"][f"{m}_cm"] for m in ("first", "grasp", "end")) < 2.0
    assert 0 <= quality["synthetic"]["found"] <= 1 and "against the truth replays" in report
    # the hybrid row: the truth replay's state and action (checked above), measured like the synthetic
    hybrid = results["hybrid_vs_truth"]
    assert hybrid["episodes"] == 1 and hybrid["truth"] == quality["truth"] and "The hybrid row's" in report
    assert (out / "rows_frames.png").is_file()
    # its reverse, the true_cube row, measured alike (the tiny random model's red speckle around
    # the pasted cube moves the detector's centroid, so its error is checked on real runs only;
    # the compositing itself by test_the_true_cube_frame_is_the_generated_one_but_for_the_cube...)
    true_cube = results["true_cube_vs_truth"]
    assert true_cube["episodes"] == 1 and true_cube["truth"] == quality["truth"] and "The true_cube row's" in report

    # a second run keeps every finished stage: nothing trained or rolled out again
    again = _run(out)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert "lerobot-train" not in again.stdout and f"Lift seed {100_000}" not in again.stdout
    assert json.loads((out / "results.json").read_text())["rows"] == rows

    # more steps take a row's training further from its last checkpoint (not from scratch),
    # and roll the new checkpoint out on its own: the rollouts at 2 steps stay as they were
    folder = out / "policies" / "seeds" / "seed-0"
    at_two = json.loads((folder / "rollouts-000002.json").read_text())
    further = _run(out, "--steps", "3", "--rows", "seeds")
    assert further.returncode == 0, further.stdout[-3000:] + further.stderr[-3000:]
    assert "from its checkpoint at step 2 to 3" in further.stdout
    resumed = json.loads((folder / "train" / "checkpoints" / "000003" / "pretrained_model" / "train_config.json").read_text())
    assert resumed["resume"] is True and resumed["steps"] == 3 and resumed["seed"] == 0
    assert json.loads((folder / "rollouts-000002.json").read_text()) == at_two
    at_three = json.loads((folder / "rollouts-000003.json").read_text())
    assert at_three["checkpoint"].endswith("000003/pretrained_model") and Path(at_three["videos"][0]).is_file()
    times = json.loads((folder / "train_time.json").read_text())
    assert 0 < times["at"]["2"] < times["at"]["3"] == times["seconds"]
    assert json.loads((out / "results.json").read_text())["rows"]["seeds"]["steps"] == 3
    # and fewer steps than a training went to read its kept checkpoint, rollouts and time at that step
    back = _run(out, "--steps", "2", "--rows", "seeds")
    assert back.returncode == 0 and "lerobot-train" not in back.stdout
    assert json.loads((out / "results.json").read_text())["rows"]["seeds"]["train_seconds"] == times["at"]["2"]


def test_wilson_intervals_match_scipys():
    """Wilson's score interval (Wilson 1927) against SciPy's independent implementation
    (``binomtest(k, n).proportion_ci(method="wilson")``), from no success to all."""
    binomtest = pytest.importorskip("scipy.stats").binomtest
    sys.path.insert(0, str(SCRIPT.parent))
    from policy import wilson

    for k, n in [(0, 50), (1, 50), (11, 50), (25, 50), (49, 50), (50, 50), (3, 7)]:
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        np.testing.assert_allclose(wilson(k, n), (ci.low, ci.high), atol=1e-4)


def test_a_folder_written_in_another_video_encoding_is_refused(tmp_path, capsys):
    sys.path.insert(0, str(SCRIPT.parent))
    from policy import ENCODINGS, main, same_encoding, video_option

    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "encoding.json").write_text("null")   # a run at LeRobot's default
    with pytest.raises(SystemExit) as refused:
        main(["--reduced", "--out", str(tmp_path / "run"), "--video-encoding", "h264-444", "--rows", "seeds"])
    assert refused.value.code == 2 and "give another --out" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["encoding.json"]
    # the recorder and the replay are asked for the run's encoding, and what they wrote is checked
    c = {"video": ENCODINGS["h264-444"]}
    assert video_option(c) == ["--video", "h264:yuv444p:10"] and video_option({"video": None}) == []
    assert same_encoding({"video": c["video"]}, c, tmp_path) == {"video": c["video"]}
    with pytest.raises(SystemExit, match="written with video encoding None, this run asks for"):
        same_encoding({"recorded": 10}, c, tmp_path)   # a recording from before --video: LeRobot's default


def test_a_killed_training_sitting_counts_the_time_up_to_the_checkpoint_it_kept(tmp_path):
    sys.path.insert(0, str(SCRIPT.parent))
    from policy import SITTING, interrupted_seconds

    folder, output = tmp_path / "row", tmp_path / "row" / "train"
    last = output / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    last.parent.mkdir(parents=True)
    last.write_text("{}")
    os.utime(last, (1000.0 + 120, 1000.0 + 120))
    assert interrupted_seconds(folder, output) == 0.0            # no sitting was under way
    (folder / SITTING).write_text(json.dumps({"started": 1000.0}))
    assert interrupted_seconds(folder, output) == 120.0          # started, saved its checkpoint 2 min later
    assert not (folder / SITTING).exists() and interrupted_seconds(folder, output) == 0.0   # counted once


def test_the_hybrid_frame_is_the_truth_but_for_the_robot_grown_by_a_pixel_and_keeps_the_cube():
    sys.path.insert(0, str(SCRIPT.parent))
    from policy import with_generated_robot

    truth, generated = np.zeros((2, 8, 8, 3), np.uint8), np.full((2, 8, 8, 3), 200, np.uint8)
    labels = np.zeros((2, 8, 8), np.int32)
    labels[0, 2:4, 2:4] = 1          # the robot in frame 0
    labels[0, 4, 2] = 2              # the cube beside it, inside the grown robot
    labels[1, 7, 7] = 1              # frame 1: the robot in a corner, not grown across frames
    out = with_generated_robot(truth, generated, labels, robot=1, keep=2)
    taken = out[..., 0] == 200
    expected = np.zeros((2, 8, 8), bool)
    expected[0, 1:5, 1:5] = True
    expected[0, 4, 2] = False
    expected[1, 6:, 6:] = True
    np.testing.assert_array_equal(taken, expected)
    assert set(np.unique(out)) == {0, 200}
    with pytest.raises(ValueError, match="disagree"):
        with_generated_robot(truth, generated[:, :4], labels, robot=1, keep=2)


def test_the_true_cube_frame_is_the_generated_one_but_for_the_cube_grown_by_a_pixel():
    sys.path.insert(0, str(SCRIPT.parent))
    from policy import with_true_cube

    truth, generated = np.full((2, 8, 8, 3), 90, np.uint8), np.full((2, 8, 8, 3), 200, np.uint8)
    labels = np.zeros((2, 8, 8), np.int32)
    labels[0, 3:5, 3:5] = 2          # the cube in frame 0
    labels[0, 0, 0] = 1              # the robot: stays generated
    out = with_true_cube(truth, generated, labels, cube=2)
    expected = np.zeros((2, 8, 8), bool)
    expected[0, 2:6, 2:6] = True     # grown by a pixel, in its own frame only
    np.testing.assert_array_equal(out[..., 0] == 90, expected)
    assert set(np.unique(out)) == {90, 200}
    with pytest.raises(ValueError, match="disagree"):
        with_true_cube(truth, generated, labels[:, :4], cube=2)


def test_a_rows_success_pools_its_training_seeds_and_keeps_each_seeds_own():
    sys.path.insert(0, str(SCRIPT.parent))
    from policy import pooled, wilson

    row = pooled({0: [True, False, False, False], 3: [True, True, False, False]})
    assert (row["success"], row["n"], row["rate"]) == (3, 8, 3 / 8)
    assert (row["low"], row["high"]) == wilson(3, 8)
    assert row["per_seed"] == {"0": {"success": 1, "n": 4}, "3": {"success": 2, "n": 4}}


def test_a_folder_of_one_training_per_row_is_refused_with_what_to_move(tmp_path):
    sys.path.insert(0, str(SCRIPT.parent))
    from policy import policy_folder

    assert policy_folder(tmp_path, "seeds", 2) == tmp_path / "policies" / "seeds" / "seed-2"
    (tmp_path / "policies" / "seeds" / "train").mkdir(parents=True)
    with pytest.raises(SystemExit, match="move its contents into .*seeds/seed-0"):
        policy_folder(tmp_path, "seeds", 0)


def test_a_folder_from_before_further_training_names_its_rollouts_and_time_by_its_step(tmp_path):
    """A training folder written when each kept one checkpoint's rollouts (``rollouts.json``, a bare
    ``seconds``) is read as the step its last checkpoint reached; asking for fewer steps than it
    went to, with no checkpoint kept there, is refused with what to give."""
    sys.path.insert(0, str(SCRIPT.parent))
    from policy import _adopt_legacy, rollouts_file, train

    folder = tmp_path / "policies" / "seeds" / "seed-0"
    state = folder / "train" / "checkpoints" / "last" / "training_state" / "training_step.json"
    state.parent.mkdir(parents=True)
    state.write_text(json.dumps({"step": 3000}))
    (folder / "rollouts.json").write_text(json.dumps({"successes": [True]}))
    (folder / "train_time.json").write_text(json.dumps({"seconds": 795.0}))
    _adopt_legacy(folder, folder / "train", folder / "train_time.json")
    assert not (folder / "rollouts.json").exists()
    assert json.loads(rollouts_file(folder, 3000).read_text()) == {"successes": [True]}
    assert json.loads((folder / "train_time.json").read_text()) == {"seconds": 795.0, "at": {"3000": 795.0}}
    with pytest.raises(SystemExit, match="trained to 3000 steps and kept no checkpoint at 1000: give --steps 3000"):
        train(tmp_path, {"steps": 1000, "save_every": 250, "batch": 8}, "seeds", 0, tmp_path / "dataset")


def test_rows_are_paired_scene_by_scene_with_mcnemars_exact_test():
    """Discordant scenes counted within each training seed (a scene only one row's policy solves),
    and McNemar's exact p checked against the binomial sum written out (20 against 5: 0.0041)."""
    import math

    sys.path.insert(0, str(SCRIPT.parent))
    from policy import comparisons, p_value, paired

    def rollouts(wins):
        return {"seeds": list(range(100, 100 + len(wins))), "successes": wins}

    a = {0: rollouts([True, True, False, False]), 1: rollouts([True, False, True, True])}
    b = {0: rollouts([True, False, True, False]), 1: rollouts([False, False, False, True]), 2: rollouts([True] * 4)}
    d = paired(a, b)
    assert (d["only_a"], d["only_b"]) == (3, 1)       # seed 0: one each; seed 1: two for a; seed 2 unpaired
    assert d["p"] == pytest.approx(2 * sum(math.comb(4, k) for k in range(2)) / 2 ** 4)
    big = paired({0: rollouts([True] * 20 + [False] * 5)}, {0: rollouts([False] * 20 + [True] * 5)})
    exact = min(1.0, 2 * sum(math.comb(25, k) for k in range(6)) / 2 ** 25)
    assert (big["only_a"], big["only_b"]) == (20, 5) and big["p"] == pytest.approx(exact) and round(exact, 4) == 0.0041
    assert paired(a, a) == {"only_a": 0, "only_b": 0, "p": 1.0}
    assert comparisons(["seeds", "truth", "synthetic", "hybrid"]) == [
        ("truth", "seeds"), ("synthetic", "seeds"), ("hybrid", "seeds"), ("synthetic", "truth"), ("hybrid", "truth"),
        ("hybrid", "synthetic")]
    assert comparisons(["truth", "true_cube"]) == [("true_cube", "truth")]   # no synthetic row to set it against
    assert comparisons(["truth"]) == []
    assert (p_value(0.665), p_value(0.004), p_value(9.85e-05)) == ("0.665", "0.004", "9.8e-05")
