"""Does synthetic data help a policy? Seeds against seeds plus synthetic, trained with LeRobot, rolled out in robosuite.

    .venv/bin/python benchmarks/policy.py [--out policy-run] [--seeds 10] [--per-seed 10]
        [--more-seeds 100] [--steps 4000] [--batch 8] [--episodes 50] [--rows seeds truth synthetic hybrid true_cube more_seeds]
        [--train-seeds 0 1 2] [--reduced]

On robosuite Lift (the cube within +-10 cm, agentview at 96x96, 5 fps: what the Lift video
model was trained on), every stage through the project's own commands, each kept once done
so that an interrupted run goes on where it stopped (a training from its last checkpoint, a
finished row's rollouts kept, per step count):

1. **record**: ``--seeds + --more-seeds`` scripted demos (episode seeds 0, 1, ...); the
   first ``--seeds`` are the seed demos, all of them the ``more_seeds`` row;
2. **expand**: ``--per-seed`` new trajectories per seed demo (the Lift demo's manifest: the
   cube moved by up to +-10 cm), ``anchordream expand``;
3. **truth**: each expanded trajectory replayed in Lift (``anchordream-robosuite-replay``):
   its simulator video, MimicGen's oracle;
4. **synthesize**: ``anchordream synthesize`` on the same manifest (the expansion is up to
   date, so the same trajectories): each rendered and painted by the Lift video model (the
   demo's, ``--model``), written with the seed episodes (``include_seeds``, ``rewrite_seeds``);
5. **datasets**, one per row, all in one action space: absolute joint targets (the next
   frame's 7 joints and gripper opening). The seed reader reads the recording with
   ``actions: false``, so the pipeline writes the next state as the action for seed and
   synthetic episodes alike (robosuite's recorded OSC deltas are never used); the replay writes
   the trajectory's next frame, the same space. Rows: ``seeds`` (the seed episodes,
   the write stage's :func:`~anchordream.stages.write.seed_episodes` through the lerobot
   writer), ``truth`` (those + the truth episodes, LeRobot's ``aggregate_datasets``),
   ``synthetic`` (the synthesize stage's dataset), ``hybrid`` (the seeds + the truth episodes
   with the robot's pixels, robosuite's segmentation grown by a pixel, taken from the synthetic
   episode of the same trajectory: the true cube and scene, the generated robot; between truth
   and synthetic it tells the generated robot's cost from the rest of the painted scene's),
   ``true_cube`` (its reverse: the seeds + each synthetic episode with the cube's pixels,
   grown by a pixel, taken from the truth replay: the generated robot and scene, the true
   cube; against ``hybrid`` it tells the painted scene's cost, against ``synthetic`` the
   painted cube's), ``more_seeds`` (every recorded demo, as ``seeds``);
6. **train**: ``lerobot-train --policy.type=act`` with the same steps, hyperparameters and
   seeds for every row (:data:`POLICY`), once per ``--train-seeds`` seed (one training of a
   row is one draw: its success moved by 15 points or more between draws), checkpoints resumable;
   a larger ``--steps`` takes a kept training further from its last checkpoint (at 3000 steps of
   batch 8 the truth row's frames are seen 6 times, the seeds' 88: the rows need different
   lengths to be compared fairly, and the same training goes on rather than starting again);
7. **rollouts**: each of a row's policies drives the Panda in Lift under robosuite's joint
   position controller (:func:`anchordream_robosuite.policy.rollout`) from the same
   ``--episodes`` held-out initial states (episode seeds from :data:`EVAL_SEED`), success as
   the task's own check; a row's success pools its training seeds' rollouts.

It writes ``report.md`` (the table with Wilson 95% intervals, training steps and wall time,
rollout counts, each training seed's own success, the goals met or missed) and
``results.json`` under ``--out``, and a few rollout videos per row and training seed under
``policies/<row>/seed-<k>/rollouts/``. ``--reduced`` is the plumbing
check the test suite runs (one seed, a tiny random video model, two training steps, one short
rollout); its numbers mean nothing.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import shutil
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")


sys.path.insert(0, str(Path(__file__).resolve().parent))
from validity import BIN, MAX_TEXT, camera, log, run, table_height, write_manifest  # noqa: E402

from anchordream import atomic  # noqa: E402

TASK = "Lift"
ROWS = ("seeds", "truth", "synthetic", "hybrid", "true_cube", "more_seeds")
#: rows whose datasets hold the truth replay's videos
TRUTH_ROWS = ("truth", "hybrid", "true_cube")
#: episode seeds of the held-out initial states (the recordings use 0, 1, ...; the Lift demo 1000 on)
EVAL_SEED = 100_000
#: the policy every row trains: ACT (Zhao et al. 2023) with a ResNet-18 trained from scratch (no
#: download here), narrowed to fit a 2-core CPU: 0.3 s a step of 8 at 96x96 (the default 512-wide
#: model and 100-step chunks measured 1.5 s); chunks of 10 actions (2 s at 5 fps), 5 executed;
#: ``--seed`` (initial weights, batch order) is the training seed, one training per ``--train-seeds``
POLICY = ["--policy.type=act", "--policy.device=cpu", "--policy.push_to_hub=false",
          "--policy.pretrained_backbone_weights=null", "--policy.dim_model=256", "--policy.n_heads=4",
          "--policy.dim_feedforward=1024", "--policy.n_encoder_layers=2", "--policy.n_decoder_layers=1",
          "--policy.chunk_size=10", "--policy.n_action_steps=5", "--num_workers=0"]


#: ``--video-encoding``: how every video this script writes is encoded (the recording, the truth
#: replay, the rows' datasets: the lerobot writer's ``video`` parameter). ``lerobot``: LeRobot's
#: default, SVT-AV1 4:2:0 at CRF 30, which halves the colour resolution a 96x96 policy sees;
#: ``h264-444``: H.264 4:4:4 at CRF 10 (full-resolution colour)
ENCODINGS = {"lerobot": None, "h264-444": {"codec": "h264", "pix_fmt": "yuv444p", "crf": 10}}


def labels(c: dict) -> dict[str, str]:
    n, extra = c["seeds"], c["seeds"] * c["per_seed"]
    return {"seeds": f"{n} recorded seeds",
            "truth": f"{n} seeds + {extra} expanded, simulator truth video (MimicGen's oracle)",
            "synthetic": f"{n} seeds + {extra} expanded, AnchorDream video",
            "hybrid": f"{n} seeds + {extra} expanded, truth video with the AnchorDream video's robot",
            "true_cube": f"{n} seeds + {extra} expanded, AnchorDream video with the truth's cube",
            "more_seeds": f"{n + c['more_seeds']} recorded seeds (more real demos)"}


def config(args) -> dict:
    if args.reduced:
        return {"seeds": 1, "per_seed": 1, "more_seeds": 1, "size": 64, "every": 4, "steps": args.steps or 2, "batch": 2,
                "save_every": 1, "episodes": 1, "videos": 1, "max_seconds": 2.0, "model": None,
                "denoise": 1, "placement_range": 0.1, "serial": True, "video": ENCODINGS[args.video_encoding],
                "train_seeds": list(dict.fromkeys(args.train_seeds))}
    steps = args.steps or 4000
    return {"seeds": args.seeds, "per_seed": args.per_seed, "more_seeds": args.more_seeds, "size": 96, "every": 4,
            "steps": steps, "batch": args.batch, "save_every": max(steps // 4, 1),
            "episodes": args.episodes, "videos": args.videos, "max_seconds": 15.0,
            "model": str(args.model) if args.model else "demo", "denoise": 20, "placement_range": 0.1,
            "video": ENCODINGS[args.video_encoding], "train_seeds": list(dict.fromkeys(args.train_seeds))}


# -- the pipeline's side -------------------------------------------------------------------
def video_model(out: Path, c: dict) -> Path:
    """The Lift demo's committed model, or (reduced) a tiny random one."""
    if c["model"] == "demo":
        from anchordream_robosuite.demo import model_folder

        return model_folder()
    if c["model"] is not None:
        return Path(c["model"])
    folder = out / "tiny-model"
    if not (folder / "model_index.json").is_file():
        from anchordream_cosmos.tiny import build_tiny_model

        build_tiny_model(folder)
    return folder


def writer_params(c: dict) -> dict:
    """The lerobot writer's parameters every row this script writes shares: its video encoding."""
    return {"video": c["video"]} if c.get("video") else {}


def manifest(out: Path, c: dict, *, episodes: list[int] | None) -> dict:
    """The Lift demo's manifest on this run's folders: the seed read without its actions (the
    next state is the action: joint targets), the seeds written with the synthetic episodes."""
    from anchordream_robosuite.demo import manifest as demo_manifest

    m = demo_manifest(video_model(out, c), c["per_seed"], table_height())
    m["name"] = "policy-lift"
    m["seed"]["path"] = str(out / "seed" / "lerobot")
    m["seed"]["params"]["actions"] = False
    if episodes is not None:
        m["seed"]["episodes"] = episodes
    m["cameras"][0]["calibration"] = str(out / "seed" / "cameras" / "agentview.yaml")
    m["backbone"]["params"]["max_sequence_length"] = MAX_TEXT
    m["backbone"]["generation"]["steps"] = c["denoise"]
    if c.get("serial"):   # a few jobs: spawning workers (each importing torch) would cost more than it saves
        m["execution"] = {"executor": "serial"}
    m["output"] = {"path": str(out / "synthesis"), "params": {"include_seeds": True, "rewrite_seeds": True,
                                                              **writer_params(c)}}
    return m


def video_option(c: dict) -> list[str]:
    """The recorder's and the replay's ``--video`` for this run's encoding (none: LeRobot's)."""
    from anchordream_robosuite.encoding import option

    return ["--video", option(c["video"])] if c["video"] else []


def same_encoding(summary: dict, c: dict, what: Path) -> dict:
    """``summary`` (the recorder's or the replay's) written in this run's video encoding, else the run stops."""
    if summary.get("video") != c["video"]:
        raise SystemExit(f"{what} was written with video encoding {summary.get('video')}, this run asks for "
                         f"{c['video']}: give another --out")
    return summary


def record_seeds(out: Path, c: dict) -> dict:
    summary = out / "seed" / "record.json"
    total = c["seeds"] + c["more_seeds"]
    if not (summary.is_file() and json.loads(summary.read_text())["recorded"] == total):
        run([BIN / "anchordream-robosuite-record", TASK, out / "seed", "--episodes", total, "--cameras", "agentview",
             "--width", c["size"], "--height", c["size"], "--placement-range", c["placement_range"],
             "--every", c["every"], *video_option(c)], out / "record.log")
    return same_encoding(json.loads(summary.read_text()), c, out / "seed")


def synthesis_manifest(out: Path, c: dict) -> Path:
    return write_manifest(out / "manifests" / "synthesize.yaml", manifest(out, c, episodes=list(range(c["seeds"]))))


def expand(out: Path, c: dict) -> dict:
    report = out / "synthesis" / "expand" / "report.json"
    if not report.is_file():
        run([BIN / "anchordream", "expand", synthesis_manifest(out, c)], out / "expand.log")
    return json.loads(report.read_text())


def replay_truth(out: Path, c: dict) -> dict:
    truth = out / "truth"
    if not (truth / "index.json").is_file():
        run([BIN / "anchordream-robosuite-replay", TASK, out / "seed", out / "synthesis", truth, "--cameras",
             "agentview", "--width", c["size"], "--height", c["size"], *video_option(c)], out / "truth.log")
    return same_encoding(json.loads((truth / "index.json").read_text()), c, truth)


def synthesize(out: Path, c: dict) -> Path:
    dataset = out / "synthesis" / "dataset"
    if not (dataset / "meta" / "info.json").is_file():
        run([BIN / "anchordream", "synthesize", synthesis_manifest(out, c)], out / "synthesize.log")
    return dataset


# -- the rows' datasets --------------------------------------------------------------------
def seed_dataset(out: Path, c: dict, target: Path, episodes: list[int] | None) -> Path:
    """The seed demos ``episodes`` (None: all) as the pipeline writes seed episodes (joint targets)."""
    if (target / "meta" / "info.json").is_file():
        return target
    from anchordream_lerobot.writer import quiet_lerobot

    from anchordream.config import load_manifest
    from anchordream.plugins import get_manager
    from anchordream.stages import RunContext
    from anchordream.stages.write import seed_episodes

    path = write_manifest(out / "manifests" / f"{target.name}.yaml", manifest(out, c, episodes=episodes))
    ctx = RunContext.from_manifest(load_manifest(path))
    quiet_lerobot()
    writer = get_manager().create("dataset_writer", "lerobot", **writer_params(c))
    log(f"writing {target.name}: seed episodes {'all' if episodes is None else len(episodes)}")
    writer.write(target, seed_episodes(ctx), 20 // c["every"], robot_type="panda")
    return target


def truth_dataset(out: Path, seeds: Path, target: Path) -> Path:
    """The seed episodes, then the truth replays, merged by LeRobot's ``aggregate_datasets``."""
    if (target / "meta" / "info.json").is_file():
        return target
    from lerobot.datasets.aggregate import aggregate_datasets

    tmp = target.with_name(target.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    log(f"writing {target.name}: {seeds.name} + the truth replays")
    with contextlib.redirect_stderr(io.StringIO()):   # its progress bars
        aggregate_datasets([f"local/{seeds.name}", "local/truth"], f"local/{target.name}",
                           roots=[seeds, out / "truth" / "lerobot"], aggr_root=tmp)
    tmp.rename(target)
    return target


def _grown(truth, generated, labels, label: int):
    """Where ``labels`` (T, H, W) is ``label``, grown by one pixel within each frame (the video
    codec's halo); ``truth`` and ``generated`` (T, H, W, 3) checked to be frames of that shape."""
    import numpy as np
    from scipy import ndimage

    if truth.shape != generated.shape or truth.shape[:3] != labels.shape:
        raise ValueError(f"truth {truth.shape}, generated {generated.shape} and labels {labels.shape} disagree")
    return ndimage.binary_dilation(labels == label, structure=np.ones((1, 3, 3), bool))


def with_generated_robot(truth, generated, labels, robot: int, keep: int):
    """``truth`` frames with the pixels of label ``robot``, grown by one pixel, taken from
    ``generated``; label ``keep`` (the cube) stays the truth's even where the grown robot covers it."""
    import numpy as np

    mask = _grown(truth, generated, labels, robot) & (labels != keep)
    return np.where(mask[..., None], generated, truth)


def with_true_cube(truth, generated, labels, cube: int):
    """``generated`` frames with the pixels of label ``cube``, grown by one pixel, taken from
    ``truth``: the reverse of :func:`with_generated_robot`."""
    import numpy as np

    return np.where(_grown(truth, generated, labels, cube)[..., None], truth, generated)


#: how each composed row makes a frame from the truth replay ``t`` (:func:`read_truth`'s), the
#: synthetic episode's frames of the same trajectory, and the replay's robot label
COMPOSE = {"hybrid": lambda t, frames, robot: with_generated_robot(t["frames"], frames, t["labels"], robot,
                                                                   t["cube_label"]),
           "true_cube": lambda t, frames, robot: with_true_cube(t["frames"], frames, t["labels"], t["cube_label"])}
#: rows made of a truth replay and the synthetic episode of the same trajectory, pixel by pixel
COMPOSED_ROWS = tuple(COMPOSE)


def composed_dataset(out: Path, c: dict, seeds: Path, target: Path) -> Path:
    """The seed episodes, then each truth replay's trajectory as row ``target.name`` composes its
    frames from the replay and the synthetic episode of the same trajectory (``hybrid``: the
    replay with the synthetic robot, :func:`with_generated_robot`; ``true_cube``: the synthetic
    episode with the replay's cube, :func:`with_true_cube`), its state and action the replay's."""
    if (target / "meta" / "info.json").is_file():
        return target
    import numpy as np
    from anchordream_lerobot.writer import quiet_lerobot
    from anchordream_robosuite.replay import read_truth
    from anchordream_robosuite.scene import task_spec
    from lerobot.datasets.aggregate import aggregate_datasets
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from anchordream.plugins import get_manager

    index = json.loads((out / "truth" / "index.json").read_text())
    camera = next(iter(index["cameras"]))
    synthesis = out / "synthesis" / "dataset"
    generated = {e["id"]: e["episode_index"] for e in json.loads(
        (synthesis / "meta" / "anchordream_episodes.json").read_text()) if e["source"] == "synthetic"}
    truth = read_truth(out / "truth", camera)
    missing = [t["id"] for t in truth if t["id"] not in generated]
    if missing:
        raise SystemExit(f"the synthetic row has no episode of truth trajectories {missing[:3]}: the {target.name} "
                         f"row needs both of the same expansion")
    quiet_lerobot()
    reader = get_manager().create("dataset_reader", "lerobot", cameras={camera: f"observation.images.{camera}"})
    table = LeRobotDataset("local/truth", root=out / "truth" / "lerobot", video_backend="pyav").hf_dataset.with_format("numpy")
    episode, state, action = (np.asarray(table[k]) for k in ("episode_index", "observation.state", "action"))
    names = list(json.loads((out / "truth" / "lerobot" / "meta" / "info.json").read_text())
                 ["features"]["observation.state"]["names"])
    text = task_spec(TASK).text

    def episodes():
        for t in truth:
            frames = reader.read_videos(synthesis, [generated[t["id"]]], [camera])[0][camera]
            if len(frames) != len(t["frames"]):
                raise SystemExit(f"trajectory {t['id']}: {len(frames)} generated frames against "
                                 f"{len(t['frames'])} in its truth replay")
            rows = episode == t["episode_index"]
            yield {"videos": {camera: COMPOSE[target.name](t, frames, index["labels"]["robot"])},
                   "state": state[rows], "action": action[rows], "task": text,
                   "state_names": names, "action_names": names,
                   "provenance": {"trajectory": t["id"], "seed_id": t["seed_id"]}}

    part, tmp = target.with_name(f"{target.name}-replays"), target.with_name(target.name + ".tmp")
    for folder in (part, tmp):
        shutil.rmtree(folder, ignore_errors=True)
    log(f"writing {target.name}: {seeds.name} + the truth replays composed with the synthetic episodes")
    get_manager().create("dataset_writer", "lerobot", **writer_params(c)).write(part, episodes(), index["fps"],
                                                                             robot_type="panda")
    written = [v[camera] for v in reader.read_videos(part, list(range(len(truth))), [camera])]
    atomic.write_json(out / f"{target.name}_vs_truth.json", against_truth(out, truth, written, target.name))
    if target.name == "hybrid":
        sheet_of_rows(out / "rows_frames.png", truth[0], written[0],
                      reader.read_videos(synthesis, [generated[truth[0]["id"]]], [camera])[0][camera])
    with contextlib.redirect_stderr(io.StringIO()):   # its progress bars
        aggregate_datasets([f"local/{seeds.name}", f"local/{part.name}"], f"local/{target.name}",
                           roots=[seeds, part], aggr_root=tmp)
    tmp.rename(target)
    shutil.rmtree(part)
    return target


def sheet_of_rows(path: Path, truth: dict, hybrid, synthetic) -> None:
    """``rows_frames.png``: one trajectory as the truth, hybrid and synthetic rows train on it,
    frame by frame (each column: truth above, hybrid, synthetic below)."""
    import numpy as np

    from anchordream.video import contact_sheet

    n = min(len(truth["frames"]), len(hybrid), len(synthetic))
    frames = np.concatenate([truth["frames"][:n], hybrid[:n], synthetic[:n]], axis=1)
    contact_sheet(frames, path, columns=8, max_frames=8,
                  title=f"{truth['id']}: truth / hybrid / synthetic")


def datasets(out: Path, c: dict, rows: list[str]) -> dict[str, Path]:
    folder = out / "datasets"
    folder.mkdir(exist_ok=True)
    made = {}
    if {"seeds", *TRUTH_ROWS} & set(rows):
        made["seeds"] = seed_dataset(out, c, folder / "seeds", list(range(c["seeds"])))
    if "truth" in rows:
        made["truth"] = truth_dataset(out, made["seeds"], folder / "truth")
    if {"synthetic", *COMPOSED_ROWS} & set(rows):
        made["synthetic"] = synthesize(out, c)
    for row in COMPOSED_ROWS:
        if row in rows:
            made[row] = composed_dataset(out, c, made["seeds"], folder / row)
    if "more_seeds" in rows:
        made["more_seeds"] = seed_dataset(out, c, folder / "more_seeds", None)
    check_one_space(made)
    return {row: made[row] for row in rows}


def check_one_space(made: dict[str, Path]) -> None:
    """Every row's dataset has the same features (names, shapes) and fps: one action space."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    def signature(path: Path):
        meta = LeRobotDatasetMetadata(f"local/{path.name}", root=path)
        return meta.fps, {k: (tuple(f["shape"]), tuple(f.get("names") or ())) for k, f in meta.features.items()
                          if k in ("observation.state", "action") or k.startswith("observation.images.")}

    signatures = {row: signature(path) for row, path in made.items()}
    first = next(iter(signatures.values()))
    odd = [row for row, s in signatures.items() if s != first]
    if odd:
        raise SystemExit(f"the rows' datasets differ in features or fps: {signatures}")


def episode_counts(path: Path) -> dict[str, int]:
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata(f"local/{path.name}", root=path)
    return {"episodes": int(meta.total_episodes), "frames": int(meta.total_frames)}


def synthetic_against_truth(out: Path) -> dict:
    """What the synthetic row trains on, against the simulator: each synthetic episode's cube (the
    colour detector, in the dataset's own decoded frames) against the truth replay of the same
    trajectory (robosuite's segmentation), as ``validity.py`` measures a generated video; the truth
    videos through the same detector beside it (the detector's own error)."""
    done = out / "synthetic_vs_truth.json"
    if done.is_file():
        return json.loads(done.read_text())
    from anchordream_robosuite.replay import read_truth

    from anchordream.plugins import get_manager

    truth = {e["id"]: e for e in read_truth(out / "truth")}
    dataset = out / "synthesis" / "dataset"
    entries = [e for e in json.loads((dataset / "meta" / "anchordream_episodes.json").read_text())
               if e["source"] == "synthetic" and e["id"] in truth]
    reader = get_manager().create("dataset_reader", "lerobot", cameras={"agentview": "observation.images.agentview"})
    videos = reader.read_videos(dataset, [e["episode_index"] for e in entries])
    summary = against_truth(out, [truth[e["id"]] for e in entries], [v["agentview"] for v in videos], "synthetic")
    atomic.write_json(done, summary)
    return summary


def against_truth(out: Path, truth: list[dict], videos: list, name: str) -> dict:
    """``videos`` (decoded from a row's dataset) against ``truth`` (the replays of the same
    trajectories, :func:`~anchordream_robosuite.replay.read_truth`): the cube's median error at
    the first frame, grasp and end, the frames showing one, the mean frame PSNR; the truth
    videos through the same detector beside them (the detector's own error)."""
    import numpy as np
    from anchordream_robosuite.fidelity import MOMENTS, ColourDetector, cube_errors, framewise_psnr, median_finite_aware

    from anchordream.trajectory import load_trajectories

    cam, detector = camera(out), ColourDetector()
    trajectories = {t.id: t for t in load_trajectories(out / "synthesis" / "trajectories")}
    measured = {name: [], "truth": []}
    psnr = []
    for t, frames in zip(truth, videos):
        measured[name].append(cube_errors(cam, t, frames, trajectories[t["id"]], detector))
        measured["truth"].append(cube_errors(cam, t, t["frames"], trajectories[t["id"]], detector))
        n = min(len(frames), len(t["frames"]))
        psnr.append(float(np.mean(framewise_psnr(frames[:n], t["frames"][:n]))))
    summary = {"episodes": len(truth), "frame_psnr": float(np.mean(psnr)) if psnr else float("nan")}
    for name, rows in measured.items():
        summary[name] = {**{f"{m}_cm": median_finite_aware(np.array([r[f"{m}_cm"] for r in rows])) for m in MOMENTS},
                         "found": float(np.mean([r["found"] for r in rows])) if rows else float("nan")}
    return summary


# -- training and rollouts -----------------------------------------------------------------
def _no_tracker() -> str:
    from importlib.metadata import version

    major, minor = (int(x) for x in version("lerobot").split(".")[:2])
    return "--trackio.enable=false" if (major, minor) >= (0, 7) else "--wandb.enable=false"


#: a training sitting under way (its start); left behind when the sitting is killed
SITTING = "train_sitting.json"


def interrupted_seconds(folder: Path, output: Path) -> float:
    """The wall time a killed training sitting kept: from its start to its last checkpoint's
    save, which the next sitting resumes from (0 when no sitting was interrupted)."""
    marker = folder / SITTING
    if not marker.is_file():
        return 0.0
    started = json.loads(marker.read_text())["started"]
    marker.unlink()
    last = output / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    return max(0.0, last.stat().st_mtime - started) if last.is_file() else 0.0


def policy_folder(out: Path, row: str, seed: int) -> Path:
    """One training of ``row`` (training seed ``seed``): its checkpoints, times and rollouts."""
    legacy = out / "policies" / row / "train"
    if legacy.is_dir():   # one training per row, before --train-seeds
        raise SystemExit(f"{legacy.parent} holds one training in the layout before --train-seeds: move its "
                         f"contents into {legacy.parent / 'seed-0'} (it was trained with --seed=0), or give another --out")
    return out / "policies" / row / f"seed-{seed}"


def trained_step(output: Path) -> int:
    """The step of a training's last checkpoint (0 when it saved none)."""
    state = output / "checkpoints" / "last" / "training_state" / "training_step.json"
    return json.loads(state.read_text())["step"] if state.is_file() else 0


def rollouts_file(folder: Path, steps: int) -> Path:
    """The rollouts of one training's checkpoint at ``steps`` (a training may be taken further,
    so each checkpoint has its own)."""
    return folder / f"rollouts-{steps:06d}.json"


def _adopt_legacy(folder: Path, output: Path, timing: Path) -> None:
    """Name the rollouts and time of a folder written before trainings could be taken further
    (``rollouts.json``, a bare ``seconds``) by the step it had reached, the only step it held."""
    reached = trained_step(output)
    legacy = folder / "rollouts.json"
    if legacy.is_file() and reached:
        legacy.rename(rollouts_file(folder, reached))
    if timing.is_file() and "at" not in (kept := json.loads(timing.read_text())) and reached:
        atomic.write_json(timing, {"seconds": kept["seconds"], "at": {str(reached): kept["seconds"]}})


def train(out: Path, c: dict, row: str, seed: int, dataset: Path) -> dict:
    """``lerobot-train`` on ``dataset`` to ``c['steps']`` with training seed ``seed``, from its last
    checkpoint when there is one: a training kept at fewer steps is taken further (ACT's
    learning rate is constant, so 3000 steps and then 7000 more is one 10000-step training, but
    for the batch order after the resume), and its ``seconds`` are the wall time of all its
    sittings up to ``c['steps']``."""
    folder = policy_folder(out, row, seed)
    folder.mkdir(parents=True, exist_ok=True)
    output = folder / "train"
    steps = c["steps"]
    final = output / "checkpoints" / f"{steps:06d}" / "pretrained_model"
    timing = folder / "train_time.json"
    _adopt_legacy(folder, output, timing)
    kept = json.loads(timing.read_text()) if timing.is_file() else {"seconds": 0.0, "at": {}}
    if lost := interrupted_seconds(folder, output):   # a killed sitting's time, up to the checkpoint it kept
        kept["seconds"] += lost
        atomic.write_json(timing, kept)
    if final.is_dir():
        return {"checkpoint": str(final), "steps": steps, "seconds": kept["at"].get(str(steps), kept["seconds"])}
    reached = trained_step(output)
    if reached > steps:
        raise SystemExit(f"{folder} was trained to {reached} steps and kept no checkpoint at {steps}: "
                         f"give --steps {reached} (or a step it kept), or another --out")
    freq = [f"--steps={steps}", f"--save_freq={c['save_every']}", f"--log_freq={max(steps // 20, 1)}"]
    if reached:
        last = output / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
        cmd = [BIN / "lerobot-train", f"--config_path={last}", "--resume=true", *freq]
        log(f"{row} seed {seed}: from its checkpoint at step {reached} to {steps}")
    else:
        shutil.rmtree(output, ignore_errors=True)   # a start that saved no checkpoint
        cmd = [BIN / "lerobot-train", f"--dataset.repo_id=local/{dataset.name}", f"--dataset.root={dataset}",
               *POLICY, f"--seed={seed}", f"--batch_size={c['batch']}", *freq, _no_tracker(), f"--output_dir={output}"]
    (folder / SITTING).write_text(json.dumps({"started": time.time()}))
    started = time.perf_counter()
    run(cmd, folder / f"train-{steps:06d}.log" if reached else folder / "train.log")
    kept["seconds"] += time.perf_counter() - started
    kept["at"][str(steps)] = kept["seconds"]
    atomic.write_json(timing, kept)
    (folder / SITTING).unlink()
    log(f"{row} seed {seed}: trained to {steps} steps ({kept['seconds']:.0f} s in all)")
    return {"checkpoint": str(final), "steps": steps, "seconds": kept["seconds"]}


def rollouts(out: Path, c: dict, row: str, seed: int, checkpoint: str) -> dict:
    folder = policy_folder(out, row, seed)
    done = rollouts_file(folder, c["steps"])
    if done.is_file():
        return json.loads(done.read_text())
    from anchordream_robosuite.policy import rollout

    started = time.perf_counter()
    result = rollout(checkpoint, TASK, seeds=list(range(EVAL_SEED, EVAL_SEED + c["episodes"])),
                     placement_range=c["placement_range"], videos=c["videos"], out=done.with_suffix(""),
                     max_seconds=c["max_seconds"], log=lambda line: log(f"{row} seed {seed}: {line}"))
    summary = {"checkpoint": checkpoint, "successes": [bool(s) for s in result.successes], "seeds": list(result.seeds),
               "videos": [str(p) for p in result.videos], "seconds": time.perf_counter() - started}
    atomic.write_json(done, summary)
    return summary


# -- the table -----------------------------------------------------------------------------
def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson's 95% score interval of a success rate (Wilson 1927)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def pooled(per_seed: dict[int, list[bool]]) -> dict:
    """A row's success over its training seeds' rollouts pooled, with Wilson's interval of the
    pool (the rollouts' own noise; the trainings' spread is each seed's rate beside it)."""
    wins = {seed: sum(map(bool, s)) for seed, s in per_seed.items()}
    n = sum(len(s) for s in per_seed.values())
    low, high = wilson(sum(wins.values()), n)
    return {"success": sum(wins.values()), "n": n, "rate": sum(wins.values()) / n if n else 0.0,
            "low": low, "high": high,
            "per_seed": {str(seed): {"success": w, "n": len(per_seed[seed])} for seed, w in wins.items()}}


def paired(a: dict[int, dict], b: dict[int, dict]) -> dict:
    """Two rows on the same held-out scenes, pair by pair: how many scenes (over the training
    seeds both have) only ``a``'s policy solves, how many only ``b``'s, and McNemar's exact
    two-sided p (a binomial test of the discordant pairs at 1/2). Every row is rolled out from the
    same initial states, so this sees a difference the rows' separate intervals can hide."""
    from scipy.stats import binomtest

    only_a = only_b = 0
    for seed in sorted(set(a) & set(b)):
        theirs = dict(zip(b[seed]["seeds"], b[seed]["successes"]))
        for scene, won in zip(a[seed]["seeds"], a[seed]["successes"]):
            if scene in theirs and bool(won) != bool(theirs[scene]):
                only_a, only_b = only_a + bool(won), only_b + bool(theirs[scene])
    n = only_a + only_b
    return {"only_a": only_a, "only_b": only_b, "p": binomtest(only_a, n).pvalue if n else 1.0}


def p_value(p: float) -> str:
    """A p for the report: three decimals, or where it is smaller two significant figures (never '0.000')."""
    return f"{p:.3f}" if p >= 0.001 else f"{p:.1e}"


def comparisons(rows: list[str]) -> list[tuple[str, str]]:
    """The row pairs the report sets side by side: every row against the seeds, the synthetic
    rows against the truth, and each composed row against the synthetic row it changes one part
    of (what that part, the truth's cube or robot, is worth to the policy)."""
    out = [(row, "seeds") for row in rows if row != "seeds" and "seeds" in rows]
    out += [(row, "truth") for row in rows if row in ("synthetic", *COMPOSED_ROWS) and "truth" in rows]
    return out + [(row, "synthetic") for row in rows if row in COMPOSED_ROWS and "synthetic" in rows]


def goals(table: dict) -> list[tuple[str, bool | None, str]]:
    out = []
    if {"seeds", "truth"} <= set(table):
        s, t = table["seeds"], table["truth"]
        out.append(("truth row above the seeds row, 95% intervals apart", t["low"] > s["high"],
                    f"{t['rate']:.0%} [{t['low']:.0%}, {t['high']:.0%}] vs {s['rate']:.0%} [{s['low']:.0%}, {s['high']:.0%}]"))
        if "synthetic" in table:
            gap = t["rate"] - s["rate"]
            recovered = (table["synthetic"]["rate"] - s["rate"]) / gap if gap > 0 else float("nan")
            out.append(("synthetic row recovers half or more of the seeds-to-truth gap",
                        bool(gap > 0 and recovered >= 0.5),
                        f"{recovered:.0%} of {gap:+.0%}" if gap > 0 else f"no gap to recover ({gap:+.0%})"))
    return out


def quality_line(q: dict, name: str = "synthetic") -> str:
    syn, t = q[name], q["truth"]

    def cm(m: str, r: dict) -> str:   # a median over frames that mostly show no cube is "lost"
        return "lost" if math.isinf(r[f"{m}_cm"]) else f"{r[f'{m}_cm']:.1f}"

    return (f"The {name} row's {q['episodes']} episodes against the truth replays of the same trajectories "
            f"(`{name}_vs_truth.json`): median cube error {cm('first', syn)} / {cm('grasp', syn)} / "
            f"{cm('end', syn)} cm at the first frame / grasp / end, the cube found in {syn['found']:.0%} of "
            f"frames, frame PSNR {q['frame_psnr']:.1f} dB; the truth videos through the same detector "
            f"{cm('first', t)} / {cm('grasp', t)} / {cm('end', t)} cm.")


def report(out: Path, c: dict, rows: dict, timings: dict, quality: dict[str, dict], pairs: dict[str, dict]) -> str:
    names = labels(c)
    lines = [f"# Does synthetic data help a policy? robosuite {TASK}", "",
             f"ACT (`{' '.join(POLICY)}`), {c['steps']} steps of batch {c['batch']} on every row, trained once "
             f"per training seed ({', '.join(map(str, c['train_seeds']))}: `--seed`); each training's policy "
             f"rolled out {c['episodes']} times from the same held-out initial states (episode seeds {EVAL_SEED}.., "
             f"the cube within +-{c['placement_range'] * 100:.0f} cm), at most {c['max_seconds']:.0f} s each; "
             f"success: the task's own check, pooled over the training seeds (Wilson's interval is the pool's; "
             f"the seeds' own rates show the trainings' spread).", "",
             "| row | episodes (frames) | success | Wilson 95% | per training seed | training steps | training wall | rollouts |",
             "|---|---|---|---|---|---|---|---|"]
    for row, r in rows.items():
        seeds = ", ".join(f"{s['success']}/{s['n']}" for s in r["per_seed"].values())
        lines.append(f"| {names[row]} | {r['episodes']} ({r['frames']}) | {r['success']}/{r['n']} = {r['rate']:.0%} | "
                     f"[{r['low']:.0%}, {r['high']:.0%}] | {seeds} | {r['steps']} | {r['train_seconds'] / 60:.1f} min | "
                     f"{r['n']} ({r['rollout_seconds'] / 60:.1f} min) |")
    for name, q in quality.items():
        lines += ["", quality_line(q, name)]
    if (out / "rows_frames.png").is_file():
        lines += ["", "One trajectory as the truth, hybrid and synthetic rows train on it:", "",
                  "![truth / hybrid / synthetic](rows_frames.png)"]
    if pairs:
        lines += ["", "Paired on the same held-out scenes (and training seeds): the scenes only one row's policy "
                  "solves, and McNemar's exact p:", "", "| rows | only the first | only the second | p |", "|---|---|---|---|"]
        lines += [f"| {key} | {d['only_a']} | {d['only_b']} | {p_value(d['p'])} |" for key, d in pairs.items()]
    lines += ["", "## Goals", ""]
    for text, met, detail in goals(rows):
        lines.append(f"- {'MET' if met else 'MISSED'}: {text} ({detail})")
    lines += [""] + [f"![{row}](rollouts_{row}.png)" for row in rows]
    lines += ["", "Rollout videos: " + ", ".join(f"[{row}]({os.path.relpath(v, out)})" for row, r in rows.items()
                                                  for v in r["videos"]), "",
              "Stage times this sitting (s): " + ", ".join(f"{k} {v:.0f}" for k, v in timings.items()), ""]
    return "\n".join(lines)


def sheets(out: Path, c: dict, table: dict) -> None:
    """``rollouts_<row>.png``: each row's first kept rollout (its first training seed's), frame by frame."""
    from anchordream.video import contact_sheet, read_video

    for row, r in table.items():
        if r["videos"]:
            frames, _ = read_video(r["videos"][0])
            done = json.loads(rollouts_file(policy_folder(out, row, c["train_seeds"][0]), c["steps"]).read_text())
            verdict = "success" if done["successes"][0] else "failure"
            contact_sheet(frames, out / f"rollouts_{row}.png", columns=10, max_frames=20,
                          title=f"{labels(c)[row]}: rollout seed {done['seeds'][0]}, {verdict}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("policy-run"))
    parser.add_argument("--seeds", type=int, default=10, help="seed demos of rows seeds, truth and synthetic")
    parser.add_argument("--per-seed", type=int, default=10, help="expanded trajectories per seed demo")
    parser.add_argument("--more-seeds", type=int, default=100, help="further recorded demos of the more_seeds row")
    parser.add_argument("--steps", type=int, default=None,
                        help="training steps of every row (default 4000, 2 with --reduced); a row trained to fewer "
                             "is taken further from its last checkpoint, and each step count keeps its own rollouts")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--episodes", type=int, default=50, help="rollouts per row")
    parser.add_argument("--videos", type=int, default=3, help="rollout videos kept per row")
    parser.add_argument("--model", type=Path, default=None, help="the video model (default: the Lift demo's)")
    parser.add_argument("--rows", nargs="+", default=list(ROWS), choices=ROWS)
    parser.add_argument("--video-encoding", choices=list(ENCODINGS), default="lerobot",
                        help="how every video the run writes is encoded (the recording, the truth replay, the rows' "
                             "datasets); keep one run's --out to one encoding")
    parser.add_argument("--train-seeds", type=int, nargs="+", default=[0],
                        help="train every row once per seed (lerobot-train --seed); a row's success pools them")
    parser.add_argument("--train-only", action="store_true", help="stop after training (rollouts another time)")
    parser.add_argument("--reduced", action="store_true", help="the test suite's plumbing check (numbers mean nothing)")
    args = parser.parse_args(argv)
    c = config(args)
    out = args.out.resolve()
    kept = out / "encoding.json"   # one --out, one encoding: another would mix datasets and policies
    if kept.is_file() and json.loads(kept.read_text()) != c["video"]:
        parser.error(f"{out} holds rows written with video encoding {json.loads(kept.read_text())}; give another "
                     f"--out for --video-encoding {args.video_encoding}")
    out.mkdir(parents=True, exist_ok=True)
    kept.write_text(json.dumps(c["video"]))
    timings: dict[str, float] = {}

    def timed(name, fn, *a):
        started = time.perf_counter()
        value = fn(*a)
        timings[name] = time.perf_counter() - started
        return value

    rows = list(args.rows)
    timed("record", record_seeds, out, c)
    if {"truth", "synthetic", *COMPOSED_ROWS} & set(rows):
        expansion = timed("expand", expand, out, c)
        log(f"expansion: {expansion.get('accepted', expansion)} accepted")
    if set(TRUTH_ROWS) & set(rows):
        truth = timed("truth", replay_truth, out, c)
        replayed = truth["episodes"]
        log(f"truth: {sum(e['success'] for e in replayed)}/{len(replayed)} replays succeed")
    made = timed("datasets", datasets, out, c, rows)
    # the synthetic (and hybrid) episodes against the truth of the same trajectories, wherever a replay is there
    quality = {}
    if "synthetic" in rows and (out / "truth" / "index.json").is_file():
        quality["synthetic"] = synthetic_against_truth(out)
    for row in COMPOSED_ROWS:
        if row in rows:
            quality[row] = json.loads((out / f"{row}_vs_truth.json").read_text())
    for name, q in quality.items():
        log(quality_line(q, name))
    seeds = c["train_seeds"]
    # seed by seed, every row: a sitting stopped early leaves whole seeds of the table, not whole rows
    trained = {(row, s): timed(f"train {row} seed {s}", train, out, c, row, s, made[row]) for s in seeds for row in rows}
    if args.train_only:
        return 0
    done = {(row, s): timed(f"rollouts {row} seed {s}", rollouts, out, c, row, s, trained[row, s]["checkpoint"])
            for s in seeds for row in rows}
    table = {}
    for row in rows:
        table[row] = {**episode_counts(made[row]), **pooled({s: done[row, s]["successes"] for s in seeds}),
                      "steps": c["steps"], "train_seconds": sum(trained[row, s]["seconds"] for s in seeds),
                      "rollout_seconds": sum(done[row, s]["seconds"] for s in seeds),
                      "videos": [v for s in seeds for v in done[row, s]["videos"]], "dataset": str(made[row])}
    pairs = {f"{a} vs {b}": paired({s: done[a, s] for s in seeds}, {s: done[b, s] for s in seeds})
             for a, b in comparisons(rows)}
    sheets(out, c, table)
    atomic.write_json(out / "results.json", {"config": c, "policy": POLICY, "rows": table,
                                             "synthetic_vs_truth": quality.get("synthetic"),
                                             "hybrid_vs_truth": quality.get("hybrid"),
                                             "true_cube_vs_truth": quality.get("true_cube"), "paired": pairs,
                                             "goals": goals(table)})
    text = report(out, c, table, timings, quality, pairs)
    atomic.write_text(out / "report.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
