"""Can the consistency score tell which generated demos to trust? Judged against robosuite's truth.

    .venv/bin/python benchmarks/consistency.py [--run validity-run] [--out RUN/consistency]
        [--steps 1500] [--shuffles 3] [--time-episodes 3]

On what ``benchmarks/validity.py`` left in ``--run`` (the Lift seeds, their expansion, the
truth replays of the expanded trajectories, the full model and its generated videos):

1. **train**: ``anchordream consistency train`` on the 50 seeds' real agentview frames, each
   labelled by the render of its own trajectory (the manifest is the run's
   ``manifests/expand.yaml`` with a ``consistency:`` section); resumable;
2. **(a) segmenter vs robosuite**: on every truth video (replays of *expanded* trajectories:
   never trained on), the IoU of the segmenter's robot mask with robosuite's own robot
   segmentation (label 1), pooled over all frames, and per episode; beside it, the ceiling:
   the render's mask against that same segmentation;
3. **(b) matched vs shuffled**: the score (worst window's IoU, 17-frame windows) of each
   video against its own trajectory's render and against ``--shuffles`` other trajectories'
   renders; the ROC AUC of the score separating the two, on the truth videos (a clean
   positive control) and on the full model's generated videos (``generated/full-step*/``);
   also the AUC of the full model's videos against the model's own shuffled-render row (each
   generated from another trajectory's render) scored against the trajectory's render;
4. **(c)** Spearman's rho between the score and the robot PSNR (inside the render's mask,
   against the truth; validity.py's measure) per generated episode;
5. **(d)** the scoring time per frame against the generate stage's (the full model generating
   ``--time-episodes`` episodes in the same process, at the same thread count);
6. **(e)** the filter's effect: the generated episodes kept by ``min_score`` (``--min-score``;
   default the median score, so half are kept) against those dropped, on validity.py's measures:
   the cube's error at the grasp (cm on the table plane, the generated cube found by the colour
   detector; lost counts as 30 cm) and the robot PSNR.

Prints the figures and writes ``results.json`` and ``scores.png`` (the score distributions)
under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import yaml  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from validity import LOST_CM, MAX_TEXT, PROMPT, camera, fit_length  # noqa: E402  (measured as validity.py does)

BIN = Path(sys.executable).parent


def log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", flush=True)


def write_manifest(run: Path, out: Path, steps: int) -> Path:
    """The run's expansion manifest, scoring with a segmenter trained into ``out/segmenter``."""
    m = yaml.safe_load((run / "manifests" / "expand.yaml").read_text())
    m["output"]["path"] = str(out / "pipeline")
    m["consistency"] = {"segmenter": str(out / "segmenter"), "params": {"steps": steps}}
    m["backbone"].pop("model", None)
    path = out / "consistency.yaml"
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    return path


def train(manifest: Path, logfile: Path) -> None:
    cmd = [BIN / "anchordream", "consistency", "train", manifest]
    log(" ".join(map(str, cmd)) + f"  (log {logfile})")
    with open(logfile, "a") as f:
        if subprocess.call([str(c) for c in cmd], stdout=f, stderr=subprocess.STDOUT):
            raise SystemExit(f"training failed:\n{logfile.read_text()[-2000:]}")
    log(logfile.read_text().strip().splitlines()[-1])


def renders(run: Path, out: Path, ids: list[str], trajectories: dict) -> dict[str, np.ndarray]:
    """Per trajectory, its render (T, H, W, 4: RGB and the robot mask as alpha): validity.py's
    cached one when there is one, else rendered here and cached the same way under ``out/renders``."""
    from safetensors.numpy import load_file, save_file

    import anchordream

    drawn, renderer = {}, None
    for i in ids:
        cached = next((p for p in (run / "renders" / f"{i}.safetensors", out / "renders" / f"{i}.safetensors")
                       if p.is_file()), None)
        if cached is None:
            if renderer is None:
                renderer = anchordream.renderer("mujoco", anchordream.embodiment("panda"))
            view = renderer.render(trajectories[i], [camera(run)])["agentview"]
            cached = out / "renders" / f"{i}.safetensors"
            cached.parent.mkdir(parents=True, exist_ok=True)
            save_file({"frames": np.concatenate([view.rgb, view.mask[..., None].astype(np.uint8) * 255], -1)},
                      str(cached))
        drawn[i] = load_file(str(cached))["frames"]
    if renderer is not None:
        renderer.close()
    return drawn


def roc_auc(positives: list[float], negatives: list[float]) -> float:
    """The probability that a positive scores above a negative (ties count half): the ROC AUC."""
    p, n = np.asarray(positives, float)[:, None], np.asarray(negatives, float)[None, :]
    return float((p > n).mean() + 0.5 * (p == n).mean())


def spearman(a, b) -> float:
    from scipy.stats import spearmanr

    return float(spearmanr(a, b).statistic)


def others(i: int, n: int, k: int) -> list[int]:
    """``k`` other indices for item ``i`` of ``n``, spread over the list."""
    return [(i + 1 + j * max(1, (n - 1) // k)) % n for j in range(min(k, n - 1))]


def pair_scores(score, videos: dict[str, np.ndarray], masks: dict[str, np.ndarray], k: int) -> tuple[dict, dict]:
    """Each video's score against its own render's mask, and against ``k`` others'."""
    ids = list(videos)
    matched, shuffled = {}, {}
    for n, i in enumerate(ids):
        video = videos[i]
        matched[i] = score(video, fit_length(masks[i], len(video)))
        shuffled[i] = [score(video, fit_length(masks[ids[j]], len(video))) for j in others(n, len(ids), k)]
    return matched, shuffled


def grasp_errors(cam, generated: dict, truth: dict, trajectories: dict) -> dict[str, float]:
    """Per generated episode, the cube's error at the grasp frame (cm on the plane of the cube's
    centre), the generated cube found by the colour detector, the truth's by its label."""
    from anchordream_robosuite.fidelity import ColourDetector, cube_errors

    detector = ColourDetector()
    grasp = {i: cube_errors(cam, truth[i], video, trajectories[i], detector)["grasp_cm"] for i, video in generated.items()}
    return {i: LOST_CM if np.isinf(cm) else cm for i, cm in grasp.items()}   # NaN: no cube in the truth


def plot(path: Path, groups: dict[str, list[float]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 3.6), dpi=100)
    bins = np.linspace(0, 1, 26)
    for label, values in groups.items():
        ax.hist(values, bins=bins, histtype="step", linewidth=1.6, density=True, label=f"{label} (n={len(values)})")
    ax.set_xlabel("consistency score (worst window's robot IoU)")
    ax.set_ylabel("density")
    ax.legend(fontsize=7, loc="upper center")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, default=Path("validity-run"), help="benchmarks/validity.py's --out")
    parser.add_argument("--out", type=Path, default=None, help="default: RUN/consistency")
    parser.add_argument("--steps", type=int, default=1500, help="segmenter training steps")
    parser.add_argument("--shuffles", type=int, default=3, help="other renders each video is scored against")
    parser.add_argument("--time-episodes", type=int, default=3, help="episodes generated to time the generate stage")
    parser.add_argument("--generated", type=Path, default=None,
                        help="the generated videos to score (default: RUN/generated/full-step<highest>)")
    parser.add_argument("--min-score", type=float, default=None, help="(e)'s threshold (default: the median score)")
    args = parser.parse_args(argv)
    run = args.run.resolve()
    out = (args.out or run / "consistency").resolve()
    manifest = write_manifest(run, out, args.steps)
    train(manifest, out / "train.log")

    import torch
    from anchordream_robosuite.fidelity import framewise_psnr
    from anchordream_robosuite.replay import read_truth

    from anchordream.config import load_manifest
    from anchordream.consistency.score import iou, score_masks
    from anchordream.consistency.segmenters import build_segmenter
    from anchordream.trajectory import load_trajectories

    m = load_manifest(manifest)
    window, condition = m.backbone.generation.window, m.backbone.generation.condition_frames
    segmenter = build_segmenter(m.consistency.name, m.consistency.params).load(m.consistency.segmenter)
    record = json.loads((out / "segmenter" / "segmenter.json").read_text())
    results: dict = {"segmenter": {k: record[k] for k in ("steps", "holdout_iou", "view_size", "trained_on")},
                     "threads": torch.get_num_threads()}

    def score(video: np.ndarray, mask: np.ndarray) -> float:
        return score_masks([segmenter.masks(video)], [mask], window, condition)["score"]

    # (a) the segmenter against robosuite's own robot segmentation, on held-out truth frames
    truth = read_truth(run / "truth")
    trajectories = {t.id: t for t in load_trajectories(run / "expansion" / "trajectories")}
    masks = {i: r[..., 3] > 0 for i, r in renders(run, out, [e["id"] for e in truth], trajectories).items()}
    started = time.perf_counter()
    predicted = {e["id"]: segmenter.masks(e["frames"]) for e in truth}
    frames = sum(len(e["frames"]) for e in truth)
    seconds_per_frame = (time.perf_counter() - started) / frames
    labels = {e["id"]: e["labels"] == 1 for e in truth}
    per_episode = [iou(predicted[i], labels[i]) for i in labels]
    ceiling = [iou(fit_length(masks[i], len(labels[i])), labels[i]) for i in labels]
    results["a"] = {"episodes": len(truth), "frames": frames,
                    "iou_pooled": iou(np.concatenate(list(predicted.values())), np.concatenate(list(labels.values()))),
                    "iou_episode_mean": float(np.mean(per_episode)), "iou_episode_min": float(np.min(per_episode)),
                    "render_vs_robosuite_iou_mean": float(np.mean(ceiling))}

    # (b) matched vs shuffled pairs: truth videos, then the full model's generated videos
    truth_videos = {e["id"]: e["frames"] for e in truth}
    t_matched, t_shuffled = pair_scores(score, truth_videos, masks, args.shuffles)
    results["b_truth"] = {"auc": roc_auc(list(t_matched.values()), sum(t_shuffled.values(), [])),
                          "matched_median": float(np.median(list(t_matched.values()))),
                          "shuffled_median": float(np.median(sum(t_shuffled.values(), [])))}
    full = [args.generated.resolve()] if args.generated else \
        sorted((run / "generated").glob("full-step*"), key=lambda p: int(p.name.rsplit("step", 1)[1]))
    groups = {"truth, own render": list(t_matched.values()), "truth, another's render": sum(t_shuffled.values(), [])}
    if full:
        from safetensors.numpy import load_file

        folder = full[-1]
        generated = {p.stem: load_file(str(p))["frames"] for p in sorted(folder.glob("*.safetensors"))}
        g_renders = renders(run, out, list(generated), trajectories)
        g_masks = {i: r[..., 3] > 0 for i, r in g_renders.items()}
        g_matched, g_shuffled = pair_scores(score, generated, g_masks, args.shuffles)
        row = folder.parent / folder.name.replace("full", "shuffled")
        conditioned_elsewhere = {i: score(load_file(str(row / f"{i}.safetensors"))["frames"],
                                          fit_length(g_masks[i], len(generated[i])))
                                 for i in generated if (row / f"{i}.safetensors").is_file()}
        results["b_generated"] = {
            "videos": str(folder), "episodes": len(generated),
            "auc": roc_auc(list(g_matched.values()), sum(g_shuffled.values(), [])),
            "matched_median": float(np.median(list(g_matched.values()))),
            "shuffled_median": float(np.median(sum(g_shuffled.values(), []))),
            "auc_vs_shuffled_render_row": roc_auc(list(g_matched.values()), list(conditioned_elsewhere.values()))
            if conditioned_elsewhere else None}
        groups.update({f"generated ({folder.name}), own render": list(g_matched.values()),
                       "generated, another's render": sum(g_shuffled.values(), [])})
        # (c) the score against the robot PSNR inside the render's mask, per generated episode
        by_id = {e["id"]: e for e in truth}
        psnr = {}
        for i, video in generated.items():
            p = framewise_psnr(video, fit_length(by_id[i]["frames"], len(video)), fit_length(g_masks[i], len(video)))
            psnr[i] = float(np.nanmean(np.where(np.isinf(p), 99, p)))
        ids = sorted(psnr)
        results["c"] = {"spearman_score_vs_robot_psnr": spearman([g_matched[i] for i in ids], [psnr[i] for i in ids]),
                        "episodes": len(ids), "robot_psnr_mean": float(np.mean(list(psnr.values())))}
        # (e) the filter: the episodes it keeps against those it drops, on the truth-based measures
        grasp_cm = grasp_errors(camera(run), generated, by_id, trajectories)
        threshold = args.min_score if args.min_score is not None else float(np.median([g_matched[i] for i in ids]))
        kept = [i for i in ids if g_matched[i] >= threshold]
        dropped = [i for i in ids if g_matched[i] < threshold]

        def summary(group):
            return {"episodes": len(group), "grasp_cm_median": float(np.nanmedian([grasp_cm[i] for i in group])),
                    "robot_psnr_mean": float(np.mean([psnr[i] for i in group]))} if group else {"episodes": 0}

        results["e"] = {"min_score": threshold, "kept": summary(kept), "dropped": summary(dropped),
                        "spearman_score_vs_grasp_cm": spearman([g_matched[i] for i in ids if np.isfinite(grasp_cm[i])],
                                                               [grasp_cm[i] for i in ids if np.isfinite(grasp_cm[i])])}
        # (d) scoring time against the generate stage's, same process, same threads
        model = run / "models" / "full" / "train" / "model"
        if model.is_dir() and args.time_episodes:
            import anchordream
            from anchordream.generation import GenerationSettings

            backbone = anchordream.backbone("cosmos", anchordream.embodiment("panda"), model=model, device="cpu",
                                            safety_checker="none", max_sequence_length=MAX_TEXT)
            g = m.backbone.generation
            settings = GenerationSettings(steps=g.steps, guidance=g.guidance, window=g.window,
                                          condition_frames=g.condition_frames, seed=0)
            timed, count = 0.0, 0
            for i in ids[:args.time_episodes]:
                render = fit_length(g_renders[i][..., :3], len(trajectories[i]))
                started = time.perf_counter()
                backbone.generate(render, PROMPT, trajectories[i], settings)
                timed += time.perf_counter() - started
                count += len(render)
            score_started = time.perf_counter()
            for i in ids[:args.time_episodes]:
                score(generated[i], fit_length(g_masks[i], len(generated[i])))
            score_time = (time.perf_counter() - score_started) / sum(len(generated[i]) for i in ids[:args.time_episodes])
            results["d"] = {"generate_s_per_frame": timed / count, "score_s_per_frame": score_time,
                            "segmenter_s_per_frame_truth": seconds_per_frame,
                            "overhead": score_time / (timed / count)}
    plot(out / "scores.png", groups)
    (out / "results.json").write_text(json.dumps(results, indent=1))
    print(report(results, out))
    return 0


def report(r: dict, out: Path) -> str:
    s = r["segmenter"]
    lines = [f"segmenter: {s['steps']} steps on {s['trained_on']['episodes']} seed episodes "
             f"({s['trained_on']['frames']} frames), held-out seed IoU vs renders {s['holdout_iou']}; "
             f"torch threads {r['threads']}",
             f"(a) IoU vs robosuite's robot segmentation on {r['a']['episodes']} truth videos ({r['a']['frames']} "
             f"frames, never trained on): pooled {r['a']['iou_pooled']:.3f}, per episode mean "
             f"{r['a']['iou_episode_mean']:.3f} (min {r['a']['iou_episode_min']:.3f}); goal >= 0.9; the render's own "
             f"mask vs robosuite {r['a']['render_vs_robosuite_iou_mean']:.3f}",
             f"(b) ROC AUC, own render vs another's: truth videos {r['b_truth']['auc']:.3f} (median score "
             f"{r['b_truth']['matched_median']:.3f} vs {r['b_truth']['shuffled_median']:.3f})"]
    if "b_generated" in r:
        b = r["b_generated"]
        row = f"; vs the model's shuffled-render row {b['auc_vs_shuffled_render_row']:.3f}" \
            if b["auc_vs_shuffled_render_row"] is not None else ""
        lines.append(f"    generated videos ({b['episodes']}, {Path(b['videos']).name}): {b['auc']:.3f} (median "
                     f"{b['matched_median']:.3f} vs {b['shuffled_median']:.3f}){row}")
        c = r["c"]
        lines.append(f"(c) Spearman rho, score vs robot PSNR per generated episode: "
                     f"{c['spearman_score_vs_robot_psnr']:.3f} ({c['episodes']} episodes, mean robot PSNR "
                     f"{c['robot_psnr_mean']:.1f} dB)")
    if "e" in r:
        e = r["e"]
        lines.append(f"(e) filter at min_score {e['min_score']:.3f}: kept {e['kept']['episodes']}, dropped "
                     f"{e['dropped']['episodes']}; cube error at the grasp (median) kept "
                     f"{e['kept'].get('grasp_cm_median', float('nan')):.1f} cm vs dropped "
                     f"{e['dropped'].get('grasp_cm_median', float('nan')):.1f} cm; robot PSNR kept "
                     f"{e['kept'].get('robot_psnr_mean', float('nan')):.1f} vs dropped "
                     f"{e['dropped'].get('robot_psnr_mean', float('nan')):.1f} dB; Spearman score vs grasp error "
                     f"{e['spearman_score_vs_grasp_cm']:.3f}")
    if "d" in r:
        d = r["d"]
        lines.append(f"(d) scoring {d['score_s_per_frame'] * 1000:.2f} ms/frame vs generating "
                     f"{d['generate_s_per_frame'] * 1000:.1f} ms/frame: +{d['overhead'] * 100:.1f}% (goal <= 10%)")
    lines.append(f"-> {out / 'results.json'}, {out / 'scores.png'}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
