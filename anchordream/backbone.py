"""The video backbone contract: what any backbone (Cosmos or a user's own) implements.

A backbone turns a robot-only render (one view, or several views of the same frames), a
task prompt and optionally the trajectory behind the render into a video of the scene,
frame for frame. Episodes longer than the backbone's window are generated window by window
(:func:`plan_windows`), each later window continuing from the last frames already made.

Also here: :func:`trajectory_features`, the per-step end-effector features a backbone
conditions on, computed with the embodiment's FK.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import AnchorDreamError
from .trajectory import Trajectory

#: columns of :func:`trajectory_features`
FEATURE_NAMES = ("x", "y", "z", "qx", "qy", "qz", "qw", "gripper")


@dataclass(frozen=True)
class GenerationSettings:
    """How to sample: the manifest's ``backbone.generation`` (see ``GenerationConfig``)."""

    steps: int = 35
    guidance: float = 7.0
    window: int = 189
    condition_frames: int = 1
    seed: int = 0
    negative_prompt: str | None = None
    fps: float | None = None   # None: the trajectory's fps, else 16

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise AnchorDreamError(f"steps must be at least 1, got {self.steps}")
        if self.condition_frames < 1 or self.condition_frames >= self.window:
            raise AnchorDreamError(
                f"condition_frames must be in [1, window), got {self.condition_frames} for window {self.window}")

    @classmethod
    def from_config(cls, config: Any) -> GenerationSettings:
        """From a manifest ``GenerationConfig`` (or anything with the same attributes)."""
        return cls(steps=config.steps, guidance=config.guidance, window=config.window,
                   condition_frames=config.condition_frames, seed=config.seed)


@dataclass(frozen=True)
class Window:
    """Frames ``[start, stop)`` of the episode generated together; the first ``condition``
    frames continue earlier output (0: the first window). ``stop`` may pass the episode's
    end, the render being padded with its last frame."""

    index: int
    start: int
    stop: int
    condition: int


@dataclass
class WindowRecord:
    """What one window was given and made, for inspection and tests."""

    window: Window
    condition_frames: np.ndarray | None   # (c, H, W, 3) tiled frames it continued from
    frames: np.ndarray                    # (window, H, W, 3) tiled frames it produced


@dataclass
class GeneratedVideo:
    """The result: one (T, H, W, 3) uint8 array per view, T the render's frame count."""

    views: list[np.ndarray]
    fps: float
    tiled: np.ndarray | None = None
    windows: list[WindowRecord] = field(default_factory=list)

    @property
    def frames(self) -> np.ndarray:
        """The single view, or the tiled frame when there are several."""
        return self.views[0] if len(self.views) == 1 else self.tiled


class Backbone(ABC):
    """A video model conditioned on robot renders; register one through
    ``anchordream_register_backbones`` (see ``examples/custom_backbone.py``)."""

    name: str = "backbone"

    @abstractmethod
    def generate(self, render: np.ndarray | Sequence[np.ndarray], prompt: str,
                 trajectory: Trajectory | None = None, settings: GenerationSettings | None = None, *,
                 context: np.ndarray | None = None) -> GeneratedVideo:
        """Generate the scene around ``render``.

        ``render``: (T, H, W, 3) uint8, or a list of such views (tiled by the backbone);
        ``trajectory``: the T-step trajectory shown in the render, or None;
        ``context``: (c, H', W', 3) uint8 frames the video starts from (a real first frame;
        tiled like the render), or None. Returns exactly T frames per view.
        """


def as_views(render: np.ndarray | Sequence[np.ndarray]) -> list[np.ndarray]:
    """The render as a list of (T, H, W, 3) uint8 views, checked; errors say what is wrong."""
    views = [render] if isinstance(render, np.ndarray) and render.ndim == 4 else list(render)
    if not views:
        raise AnchorDreamError("render has no views; give a (T, H, W, 3) uint8 array or a list of them")
    out = []
    for i, v in enumerate(views):
        v = np.asarray(v)
        if v.ndim != 4 or v.shape[-1] != 3:
            raise AnchorDreamError(f"render view {i} must be (T, H, W, 3), got shape {v.shape}")
        if v.dtype != np.uint8:
            raise AnchorDreamError(f"render view {i} must be uint8 RGB, got {v.dtype}")
        if len(v) == 0:
            raise AnchorDreamError(f"render view {i} has no frames")
        if out and v.shape != out[0].shape:
            raise AnchorDreamError(
                f"render view {i} has shape {v.shape} but view 0 has {out[0].shape}; "
                "render every camera at the same size and frame count")
        out.append(v)
    return out


def plan_windows(total: int, window: int, condition_frames: int) -> list[Window]:
    """Windows of ``window`` frames covering ``total``; each after the first starts
    ``condition_frames`` before the previous one's end."""
    if total < 1:
        raise AnchorDreamError("cannot generate an episode with no frames")
    if not 1 <= condition_frames < window:
        raise AnchorDreamError(f"condition_frames must be in [1, {window}), got {condition_frames}")
    windows = [Window(0, 0, window, 0)]
    while windows[-1].stop < total:
        start = windows[-1].stop - condition_frames
        windows.append(Window(len(windows), start, start + window, condition_frames))
    return windows


def pad_frames(frames: np.ndarray, count: int) -> np.ndarray:
    """``frames`` extended to ``count`` by repeating its last frame."""
    if len(frames) >= count:
        return frames[:count]
    return np.concatenate([frames, np.repeat(frames[-1:], count - len(frames), axis=0)])


def in_window_flag(total: int, window: Window) -> np.ndarray:
    """(total,) float32: 1 for the episode's steps inside ``window``, else 0."""
    flag = np.zeros(total, np.float32)
    flag[window.start:min(window.stop, total)] = 1
    return flag


def trajectory_features(trajectory: Trajectory, embodiment: Any, frame: str = "tcp") -> np.ndarray:
    """(T, 8) float32 per step: end-effector position (m, base frame), quaternion
    (x, y, z, w, w >= 0) from ``embodiment.fk(q, frame)``, gripper opening / max opening."""
    if list(getattr(embodiment, "joint_names", [])) and trajectory.joints.shape[1] != len(embodiment.joint_names):
        raise AnchorDreamError(
            f"trajectory {trajectory.id!r} has {trajectory.joints.shape[1]} joints but embodiment "
            f"{getattr(embodiment, 'name', '?')!r} has {len(embodiment.joint_names)}; use the trajectory's own embodiment")
    poses = np.stack([np.asarray(embodiment.fk(q, frame=frame), dtype=np.float64) for q in trajectory.joints])
    quat = rotation_to_quaternion(poses[:, :3, :3])
    max_opening = float(getattr(embodiment, "max_opening", 0) or 0)
    if max_opening <= 0:
        raise AnchorDreamError(f"embodiment {getattr(embodiment, 'name', '?')!r} has no positive max_opening")
    gripper = np.clip(trajectory.gripper / max_opening, 0.0, 1.0)
    return np.concatenate([poses[:, :3, 3], quat, gripper[:, None]], axis=1).astype(np.float32)


def rotation_to_quaternion(rotations: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices -> (N, 4) unit quaternions (x, y, z, w) with w >= 0."""
    r = np.asarray(rotations, dtype=np.float64)
    # Shepperd's method: build from the largest of w, x, y, z for numerical stability.
    tr = np.trace(r, axis1=1, axis2=2)
    cands = np.stack([1 + tr, 1 + 2 * r[:, 0, 0] - tr, 1 + 2 * r[:, 1, 1] - tr, 1 + 2 * r[:, 2, 2] - tr], axis=1)
    best = np.argmax(cands, axis=1)
    q = np.empty((len(r), 4))
    for i, (m, k) in enumerate(zip(r, best)):
        s = 2 * np.sqrt(max(cands[i, k], 1e-12))
        if k == 0:
            q[i] = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
        elif k == 1:
            q[i] = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
        elif k == 2:
            q[i] = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
        else:
            q[i] = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(q[:, 3:4] < 0, -q, q)
