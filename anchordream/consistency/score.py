"""The consistency score: does a generated video show the robot where its render drew it?

Per generated window, the IoU of the segmenter's robot mask on the generated frames with the
render's robot mask, pooled over the window's frames and the cameras' views (frames where
neither shows the robot count for nothing; a window where neither ever does scores 1). A
window's frames are those it made: the first window's all, a later one's after the
``condition_frames`` it carried over from the one before, so every frame is scored once. An
episode's score is its worst window's (one window that drifts is enough to teach a wrong
action); the mean and every window's IoU are kept beside it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..generation.windows import plan_windows


def iou(predicted: np.ndarray, expected: np.ndarray) -> float:
    """Intersection over union of two boolean masks, pooled over all their pixels (1 when both are empty)."""
    predicted, expected = np.asarray(predicted, bool), np.asarray(expected, bool)
    union = np.logical_or(predicted, expected).sum()
    return 1.0 if union == 0 else float(np.logical_and(predicted, expected).sum() / union)


def window_spans(total: int, window: int, condition_frames: int) -> list[tuple[int, int]]:
    """``[start, stop)`` of the frames each generated window made, in order (they tile ``total``)."""
    spans = []
    for w in plan_windows(total, window, condition_frames):
        start, stop = w.start + w.condition, min(w.stop, total)
        if start < stop:
            spans.append((start, stop))
    return spans


def score_masks(predicted: Sequence[np.ndarray], expected: Sequence[np.ndarray], window: int,
                condition_frames: int) -> dict[str, Any]:
    """The score of one episode from per-view masks, (T, H, W) bool each: ``score`` (the worst
    window's IoU), ``mean`` (over windows) and ``windows`` (every window's IoU, in order)."""
    total = min(min(len(p) for p in predicted), min(len(e) for e in expected))
    ious = [iou(np.stack([p[a:b] for p in predicted]), np.stack([e[a:b] for e in expected]))
            for a, b in window_spans(total, window, condition_frames)]
    return {"score": round(min(ious), 4), "mean": round(float(np.mean(ious)), 4),
            "windows": [round(v, 4) for v in ious]}


@dataclass
class Scorer:
    """Scores generated videos with one trained segmenter (picklable: a worker loads it once)."""

    #: the segmenter plugin and its parameters (``consistency.name``, ``consistency.params``)
    name: str
    params: dict[str, Any]
    #: its trained folder (``consistency.segmenter``)
    folder: Path
    #: the key of the trained segmenter: a score made under another key is made again
    key: str
    window: int
    condition_frames: int

    def load(self):
        from .segmenters import build_segmenter

        cached = _loaded.get(self.key)
        if cached is None:
            cached = _loaded[self.key] = build_segmenter(self.name, self.params).load(self.folder)
        return cached

    def score(self, views: Sequence[np.ndarray], masks: Sequence[np.ndarray]) -> dict[str, Any]:
        """The score of one generated video: ``views`` (T, H, W, 3) uint8 per camera, ``masks``
        (T, H, W) bool per camera, the render's; the result carries the segmenter's key."""
        segmenter = self.load()
        predicted = [segmenter.masks(v) for v in views]
        return {**score_masks(predicted, masks, self.window, self.condition_frames), "segmenter": self.key}


_loaded: dict[str, Any] = {}


def plot_scores(scores: Mapping[str, float], path: Path, threshold: float | None = None,
                title: str = "consistency score") -> Path:
    """A histogram of per-episode scores (with the filter's threshold, if any), as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .. import atomic

    values = np.asarray(list(scores.values()), float)
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    ax.hist(values, bins=np.linspace(0, 1, 21), color="#4477aa", edgecolor="white")
    if threshold is not None:
        kept = int((values >= threshold).sum())
        ax.axvline(threshold, color="#cc3311", linestyle="--",
                   label=f"min_score {threshold:g}: {kept} kept, {len(values) - kept} dropped")
        ax.legend(loc="upper left", fontsize=8)
    ax.set_xlim(0, 1)
    ax.set_xlabel("worst window's robot IoU (generated vs render)")
    ax.set_ylabel("episodes")
    median = f", median {np.median(values):.3f}" if len(values) else ""
    ax.set_title(f"{title}: {len(values)} episodes{median}", fontsize=10)
    fig.tight_layout()
    with atomic.replacing(path, ".png") as tmp:
        fig.savefig(tmp)
    plt.close(fig)
    return path
