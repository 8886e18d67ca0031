"""Several camera views in one frame, and back.

The video model sees all cameras at once as one tiled frame (the paper tiles views
spatially). Layouts: ``1xN`` side by side, or ``2x2`` with black padding when there are 3
views. ``auto`` picks 1 -> 1x1, 2 -> 1x2, 3 -> 2x2 (black fourth tile), 4 -> 2x2,
more -> 1xN.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import AnchorDreamError


@dataclass(frozen=True)
class TileLayout:
    rows: int
    cols: int
    n_views: int
    height: int
    width: int

    @classmethod
    def for_views(cls, n_views: int, height: int, width: int, mode: str = "auto") -> TileLayout:
        if n_views < 1:
            raise AnchorDreamError("tiling needs at least one view")
        if mode == "auto":
            mode = "2x2" if n_views in (3, 4) else "1xN"
        if mode == "1xN":
            return cls(1, n_views, n_views, height, width)
        if mode == "2x2":
            if n_views > 4:
                raise AnchorDreamError(f"a 2x2 layout holds at most 4 views, got {n_views}; use 1xN")
            return cls(2, 2, n_views, height, width)
        raise AnchorDreamError(f"unknown tile layout {mode!r}; use auto, 1xN or 2x2")

    @property
    def frame_shape(self) -> tuple[int, int]:
        """(height, width) of the tiled frame."""
        return self.rows * self.height, self.cols * self.width

    def cell(self, index: int) -> tuple[slice, slice]:
        r, c = divmod(index, self.cols)
        return (slice(r * self.height, (r + 1) * self.height),
                slice(c * self.width, (c + 1) * self.width))


def tile(views: Sequence[np.ndarray], layout: TileLayout | None = None) -> np.ndarray:
    """Tile views of shape (T, H, W, C) (all equal) into (T, rows*H, cols*W, C)."""
    if not views:
        raise AnchorDreamError("tiling needs at least one view")
    first = np.asarray(views[0])
    if first.ndim != 4:
        raise AnchorDreamError(f"each view must be (T, H, W, C), got shape {first.shape}")
    for i, v in enumerate(views):
        if np.shape(v) != first.shape:
            raise AnchorDreamError(
                f"view {i} has shape {np.shape(v)} but view 0 has {first.shape}; "
                "render every camera at the same size and frame count")
    t, h, w, c = first.shape
    layout = layout or TileLayout.for_views(len(views), h, w)
    if (layout.height, layout.width, layout.n_views) != (h, w, len(views)):
        raise AnchorDreamError(
            f"layout is for {layout.n_views} views of {layout.height}x{layout.width}, "
            f"got {len(views)} of {h}x{w}")
    out = np.zeros((t, *layout.frame_shape, c), dtype=first.dtype)
    for i, v in enumerate(views):
        rs, cs = layout.cell(i)
        out[:, rs, cs] = v
    return out


def untile(frames: np.ndarray, layout: TileLayout) -> list[np.ndarray]:
    """Split tiled frames (T, rows*H, cols*W, C) back into the views, padding dropped."""
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[1:3] != layout.frame_shape:
        raise AnchorDreamError(
            f"tiled frames must be (T, {layout.frame_shape[0]}, {layout.frame_shape[1]}, C), "
            f"got {frames.shape}")
    views = []
    for i in range(layout.n_views):
        rs, cs = layout.cell(i)
        views.append(np.ascontiguousarray(frames[:, rs, cs]))
    return views
