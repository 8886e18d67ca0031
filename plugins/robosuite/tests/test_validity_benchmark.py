"""benchmarks/validity.py end to end in its reduced configuration: the plumbing and the metrics.

Two seeds, tiny models and a couple of training steps, so its numbers mean nothing; what it
checks is that every stage runs through the project's own commands, that the measurement
aligns each generated video with its truth (the truth video itself, its cube found by the colour
detector, is off by the detector's own sub-pixel error only, and the truth's first frame held
still matches it at frame 0), and that an interrupted
run picks up where it stopped instead of starting over.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("anchordream_cosmos", reason="the cosmos plugin is not installed")
# its own unit of work: it records its own seeds, so it need not wait for robosuite's group
pytestmark = pytest.mark.xdist_group("validity")

SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "validity.py"


def _run(out: Path, *args: str) -> subprocess.CompletedProcess:
    # every sitting trains the generation's first window for half its samples, and gives the models
    # with trajectory tokens a summary in the timestep embedding (issue 22's options)
    return subprocess.run([sys.executable, str(SCRIPT), "--reduced", "--out", str(out), "--first-window-share", "0.5",
                           "--trajectory-summary", "4", *args], capture_output=True,
                          text=True, timeout=900, env={**os.environ, "ANCHORDREAM_PROGRESS": "0"})


def _validity_module():
    """benchmarks/validity.py imported as a module (it is a script, not a package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("validity_benchmark", SCRIPT)
    validity = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(validity)
    return validity


def test_the_reduced_benchmark_runs_every_stage_and_measures_the_truth_as_exact(tmp_path):
    out = tmp_path / "validity"
    done = _run(out)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    results = json.loads((out / "results.json").read_text())
    rows = results["results"]
    assert set(rows) == {"full", "no_render", "no_trajectory", "shuffled", "shuffled_trajectory", "seed_video",
                         "still_first_frame", "mean_frame", "token_scale", "truth"}
    truth = rows["truth"]
    assert max(truth["first_px"], truth["grasp_px"], truth["end_px"]) < 1.5 and truth["found"] > 0.9
    assert truth["robot_psnr"] == truth["frame_psnr"] == 99   # identical frames (inf, reported as 99)
    # the still first frame is the truth at frame 0: the same error there
    assert rows["still_first_frame"]["first_px"] == truth["first_px"]
    assert results["detector"]["found"] > 0.9 and results["detector"]["median_px"] < 1.0
    # for scale, the truth at the full model's token size: pixels per latent times latents per token
    init = out / "models" / "full" / "init"
    side = (json.loads((init / "vae" / "config.json").read_text())["spatial_compression_ratio"]
            * json.loads((init / "transformer" / "config.json").read_text())["patch_size"][1])
    assert rows["token_scale"]["side"] == side and rows["token_scale"]["robot_psnr"] < 99
    report = (out / "report.md").read_text()
    assert f"| reference: the truth blurred to the full model's token size ({side}x{side} px) |" in report
    # the one-step denoising check on training windows and on the held-out truth the rows are measured on
    by_sigma = results["trained"]["full"]["by_sigma"]
    assert set(by_sigma) == {"train", "held_out"} and all(len(v) == 6 and all(np.isfinite(list(v.values())))
                                                         for v in by_sigma.values())
    assert "; held-out " in report
    assert "| full model (render + trajectory + text) |" in report and "## Goals" in report
    assert "trajectory tokens of rotation_6d features, standardised" in report   # anchordream-cosmos-init's default
    assert "50% of samples the generation's first window" in report
    assert "a summary of 4 steps in the timestep embedding" in report
    trained = yaml.safe_load((out / "models" / "full" / "train.yaml").read_text())
    assert trained["train"]["params"]["first_window_share"] == 0.5
    built = {row: json.loads((out / "models" / row / "init" / "transformer" / "config.json").read_text())
             for row in ("full", "no_render", "no_trajectory")}
    assert {row: (b["trajectory_length"], b["trajectory_summary_steps"]) for row, b in built.items()} == {
        "full": (64, 4), "no_render": (64, 4), "no_trajectory": (0, 0)}
    # the ablations against the full model, trajectory by trajectory
    assert "## What each input adds" in report and "| trained without trajectory tokens |" in report
    assert all(len(rows[name]["per"]["grasp_cm"]) == len(rows["full"]["curves"]) for name in rows)
    # robot PSNR frame by frame: its mean is the table's, and the report follows it window by window
    for name in ("full", "still_first_frame"):
        curves = rows[name]["robot_curves"]
        assert [len(c) for c in curves] == [len(c) for c in rows[name]["curves"]]
        assert np.isclose(np.mean([np.nanmean(c) for c in curves]), rows[name]["robot_psnr"], atol=0.01)   # kept to 0.01 dB
    # the still floor's frame 0 is the truth (99 dB in its mean); the goal says what it is without it
    still = rows["still_first_frame"]
    assert still["robot_psnr_after_first"] < still["robot_psnr"] and np.isclose(
        still["robot_psnr_after_first"], np.mean([np.nanmean(c[1:]) for c in still["robot_curves"]]), atol=0.01)
    assert f"from frame 1 on, {rows['full']['robot_psnr_after_first']:.1f} vs " in report
    assert "Full model's robot PSNR through the video (each window's new frames): frame 0 " in report
    assert "window 2 (frames 9 to " in report
    for picture in ("loss.png", "error_by_frame.png", "robot_psnr_by_frame.png", "sheet_full.png",
                    "sheet_shuffled.png"):
        assert (out / picture).stat().st_size > 1000, picture
    # the tokens' share of the first window's loss, from the full row's own training manifest
    run_files = sorted(str(p.relative_to(out)) for p in (out / "models" / "full" / "train").rglob("*"))
    reliance = subprocess.run([sys.executable, str(SCRIPT.with_name("token_reliance.py")),
                               str(out / "models" / "full" / "train.yaml"), "--model",
                               str(out / "models" / "full" / "train" / "model"), "--batches", "2"],
                              capture_output=True, text=True, timeout=600)
    assert reliance.returncode == 0, reliance.stdout[-2000:] + reliance.stderr[-2000:]
    assert "with its own trajectory tokens" in reliance.stdout and "of 2 batches" in reliance.stdout
    assert sorted(str(p.relative_to(out)) for p in (out / "models" / "full" / "train").rglob("*")) == run_files
    wrong = subprocess.run([sys.executable, str(SCRIPT.with_name("token_reliance.py")), str(out / "models" / "full"
                            / "train.yaml"), "--model", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert wrong.returncode == 2 and "not a model folder" in wrong.stderr and "Traceback" not in wrong.stderr
    # a second sitting finds every stage done: nothing is recorded, trained or generated again
    again = _run(out)
    assert again.returncode == 0, again.stderr[-2000:]
    assert "anchordream train" not in again.stdout and "anchordream-robosuite-record" not in again.stdout
    # a model trained elsewhere measured as the full row: nothing trained for it, its videos kept apart
    # (only the tokens swapped: --swaps picks the test-time rows)
    given = _run(out, "--rows", "full", "--full-model", str(out / "models" / "full" / "train" / "model"),
                 "--swaps", "tokens")
    assert given.returncode == 0, given.stdout[-2000:] + given.stderr[-2000:]
    assert "anchordream train" not in given.stdout and "given:" in (out / "report.md").read_text()
    assert len(list((out / "generated").glob("shuffled_trajectory-given-*/*.safetensors"))) == len(rows["full"]["curves"])
    assert not list((out / "generated").glob("shuffled-given-*"))
    assert "shuffled" not in json.loads((out / "results.json").read_text())["results"]
    # each window continuing from the last two generated frames: the same model, its videos kept apart
    carried = _run(out, "--rows", "full", "--full-model", str(out / "models" / "full" / "train" / "model"),
                   "--swaps", "--condition-frames", "2")
    assert carried.returncode == 0, carried.stdout[-2000:] + carried.stderr[-2000:]
    assert len(list((out / "generated").glob("full-given-*-condition2/*.safetensors"))) == len(rows["full"]["curves"])
    assert "each continuing from the last 2 generated" in (out / "report.md").read_text()
    too_many = _run(out, "--rows", "full", "--condition-frames", "9")
    assert too_many.returncode == 2 and "--condition-frames must be" in too_many.stderr
    # the trained model trained on from (--init-model) on renders with the key-state ghost: no new
    # init, its own folder, a model that records its renders, its renders and videos kept apart
    trained_model = out / "models" / "full" / "train" / "model"
    ghosted = _run(out, "--rows", "full", "--init-model", str(trained_model), "--swaps", "tokens",
                   "--key-state-ghost", "0.5")
    assert ghosted.returncode == 0, ghosted.stdout[-2000:] + ghosted.stderr[-2000:]
    assert "anchordream train" in ghosted.stdout and "anchordream-cosmos-init" not in ghosted.stdout
    [folder] = (out / "models").glob("full-from*-ghost0.5")
    assert yaml.safe_load((folder / "train.yaml").read_text())["backbone"]["model"] == str(trained_model)
    config = json.loads((folder / "train" / "model" / "transformer" / "config.json").read_text())
    assert config["render_key_state_ghost"] == 0.5
    report = (out / "report.md").read_text()
    assert "key-state ghost" in report and "--init-model" in report
    assert len(list((out / "generated").glob("full-step2-*-from*-ghost0.5/*.safetensors"))) == len(rows["full"]["curves"])
    from safetensors.numpy import load_file

    for drawn in (out / "renders-ghost0.5").glob("*.safetensors"):
        plain, ghost = (load_file(str(f))["frames"] for f in (out / "renders" / drawn.name, drawn))
        np.testing.assert_array_equal(plain[..., 3], ghost[..., 3])   # the robot's mask is its own
        changed = (plain != ghost).any(axis=-1)
        assert changed.any() and (ghost[changed][:, :2] == 0).all()   # the ghost, in blue, before the grasp
    # the same row asked for with other settings: refused in one line, the kept model untouched
    settings = json.loads((out / "models" / "full" / "settings.json").read_text())
    assert "--trajectory-summary" in settings["init"] and settings["train"]["params"]["first_window_share"] == 0.5
    kept = sorted((p.name, p.stat().st_mtime_ns) for p in (out / "models" / "full" / "train" / "model").rglob("*"))
    other = _run(out, "--rows", "full", "--first-window-share", "0.25")
    assert other.returncode != 0 and "Traceback" not in other.stderr
    assert "holds a full model made with other settings (first_window_share)" in other.stderr
    assert sorted((p.name, p.stat().st_mtime_ns) for p in (out / "models" / "full" / "train" / "model").rglob("*")) == kept
    missing = _run(out, "--rows", "full", "--full-model", str(tmp_path / "nowhere"))
    assert missing.returncode != 0 and "--full-model" in missing.stderr and "Traceback" not in missing.stderr
    missing = _run(out, "--rows", "full", "--init-model", str(tmp_path / "nowhere"))
    assert missing.returncode != 0 and "--init-model" in missing.stderr and "Traceback" not in missing.stderr


def test_a_paired_comparison_gives_the_shift_between_rows_and_counts_a_lost_cube_at_30_cm():
    validity = _validity_module()
    full = [1.0, 2.0, 3.0, 4.0, 5.0]
    moved = validity.paired_effect([x + 2.5 for x in full], full)      # every trajectory 2.5 cm worse
    assert moved == {"median": 2.5, "low": 2.5, "high": 2.5, "worse": 5, "n": 5, "found_median": 2.5, "found_n": 5}
    same = validity.paired_effect(full, full)
    assert (same["median"], same["worse"]) == (0.0, 0)
    lost = validity.paired_effect([float("inf")] * 5, full)             # lost everywhere: 30 cm each
    assert lost["median"] == 27.0 and lost["worse"] == 5 and lost["found_n"] == 0
    partly = validity.paired_effect([1.0, float("inf"), 9.0], [2.0, 3.0, 4.0])   # found on two: -1 and +5
    assert (partly["found_median"], partly["found_n"]) == (2.0, 2)
    assert validity.paired_effect([float("nan")], [1.0])["n"] == 0


def test_bf16_training_reaches_the_rows_manifest_and_keeps_its_models_apart(tmp_path):
    validity = _validity_module()
    base = {"per_seed": 1, "window": 9, "denoise": 2, "ghost": 1.0, "steps": 10, "batch": 2, "checkpoint_every": 5}
    for precision, suffix, params in (("no", "full-ghost1", {}), ("bf16", "full-ghost1-bf16", {"mixed_precision": "bf16"})):
        c = {**base, "precision": precision}
        assert validity.row_folder(tmp_path, c, "full").name == suffix
        train = validity.manifest(tmp_path, c, "full", model=tmp_path / "init")["train"]["params"]
        assert {k: v for k, v in train.items() if k == "mixed_precision"} == params


def test_a_row_trained_on_to_more_steps_keeps_the_warmup_it_began_with(tmp_path):
    validity = _validity_module()
    c = {"per_seed": 1, "window": 9, "denoise": 2, "steps": 1300, "batch": 2, "checkpoint_every": 100}
    first = validity.manifest(tmp_path, c, "full", model=tmp_path / "init")["train"]
    assert first["params"]["warmup_steps"] == 130
    validity.keep_warmup(first)                                  # a new row: its own steps decide
    assert first["params"]["warmup_steps"] == 130
    # its first sitting stopped at a checkpoint (the trainer's state.json records its settings)
    state = Path(first["output"]) / "checkpoints" / "step-001300" / "state.json"
    state.parent.mkdir(parents=True)
    state.write_text(json.dumps({"step": 1300, "settings": {"params": first["params"]}}))
    more = validity.manifest(tmp_path, {**c, "steps": 2300}, "full", model=tmp_path / "init")["train"]
    assert more["params"]["warmup_steps"] == 200                 # what 2300 steps alone would give
    validity.keep_warmup(more)
    assert more["params"]["warmup_steps"] == 130 and more["steps"] == 2300


def test_generated_videos_are_kept_by_the_models_weights_not_only_its_step(tmp_path):
    """A row made anew at the same step (another autoencoder fit, so other weights) must not
    read the videos the model before it generated."""
    validity = _validity_module()
    c = {"condition": 1, "ghost": 1.0, "precision": "bf16"}

    def model(name: str, weights: bytes) -> dict:
        folder = tmp_path / name / "transformer"
        folder.mkdir(parents=True)
        (folder / "diffusion_pytorch_model.safetensors").write_bytes(weights)
        return {"model": tmp_path / name, "steps": 2300}

    old, new, same = model("old", b"one"), model("new", b"two"), model("again", b"one")
    folders = [validity.generated_folder(tmp_path, c, "full", "full", m) for m in (old, new, same)]
    assert folders[0] != folders[1] and folders[0] == folders[2]
    assert folders[0].name.startswith("full-step2300-") and folders[0].name.endswith("-ghost1-bf16")
    further = validity.generated_folder(tmp_path, c, "full", "full", {**old, "steps": 2400})
    assert further != folders[0]
    given = validity.generated_folder(tmp_path, c, "shuffled", "full", {"model": tmp_path / "x", "given": "abc"})
    assert given.name == "shuffled-given-abc-ghost1-bf16"


def test_two_runs_are_compared_trajectory_by_trajectory_and_other_trajectories_are_refused(tmp_path):
    compare = SCRIPT.with_name("validity_compare.py")

    def results(path, shift, ids):
        per = {"first_cm": [1.0 + shift, 2.0 + shift, 3.0 + shift], "grasp_cm": [1.0, float("inf"), 2.0],
               "end_cm": [4.0, 4.0, 4.0], "robot_psnr": [12.0 + shift, 12.0, 12.0]}
        path.write_text(json.dumps({"evaluated": ids, "results": {"full": {"per": per}}}))
        return path

    base = results(tmp_path / "base.json", 0.0, ["a", "b", "c"])
    other = results(tmp_path / "other.json", 1.5, ["a", "b", "c"])
    done = subprocess.run([sys.executable, str(compare), str(base), str(other), "--labels", "plain", "ghosted"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "ghosted minus plain" in done.stdout
    row = next(line for line in done.stdout.splitlines() if line.startswith("| full |"))
    # every first frame 1.5 cm worse; the grasp the same (a lost cube on both); the end the same
    assert "+1.5 [+1.5, +1.5] cm, worse on 3 of 3" in row and "+0.0 [+0.0, +0.0] cm, worse on 0 of 3" in row
    assert row.endswith("| +0.5 dB |")
    elsewhere = results(tmp_path / "elsewhere.json", 0.0, ["a", "b", "d"])
    refused = subprocess.run([sys.executable, str(compare), str(base), str(elsewhere)],
                             capture_output=True, text=True, timeout=120)
    assert refused.returncode != 0 and "different trajectories" in refused.stderr
    assert "Traceback" not in refused.stderr
