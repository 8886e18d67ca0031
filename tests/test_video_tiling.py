"""Video files and view tiling shared by rendering and generation."""

from __future__ import annotations

import numpy as np
import pytest

from anchordream.errors import AnchorDreamError
from anchordream.tiling import TileLayout, tile, untile
from anchordream.video import contact_sheet, read_video, write_video


def clip(t=5, h=24, w=32, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (t, h, w, 3), dtype=np.uint8)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_tile_roundtrip(n):
    views = [clip(seed=i) for i in range(n)]
    layout = TileLayout.for_views(n, 24, 32)
    tiled = tile(views, layout)
    expected = {1: (24, 32), 2: (24, 64), 3: (48, 64), 4: (48, 64), 5: (24, 160)}[n]
    assert tiled.shape == (5, *expected, 3)
    back = untile(tiled, layout)
    assert len(back) == n and all(np.array_equal(a, b) for a, b in zip(views, back))
    if n == 3:
        assert not tiled[:, 24:, 32:].any(), "the fourth tile of a 2x2 with 3 views is black"


def test_tile_errors():
    with pytest.raises(AnchorDreamError, match="view 1 has shape"):
        tile([clip(), clip(h=10)])
    with pytest.raises(AnchorDreamError, match="at most 4"):
        TileLayout.for_views(5, 8, 8, mode="2x2")
    with pytest.raises(AnchorDreamError, match="tiled frames must be"):
        untile(clip(), TileLayout.for_views(2, 24, 32))


def test_lossless_video_is_bit_exact(tmp_path):
    frames = clip(t=7, h=23, w=31)
    path = write_video(tmp_path / "a.mp4", frames, fps=15, quality="lossless")
    back, fps = read_video(path)
    assert np.array_equal(back, frames) and fps == pytest.approx(15)


def test_high_quality_video_is_close(tmp_path):
    # smooth content, as renders are: near-lossless, not bit-exact
    y, x = np.mgrid[0:48, 0:64]
    frames = np.stack([np.stack([(x * 4 + t) % 256, (y * 5) % 256, np.full_like(x, 128)], -1)
                       for t in range(6)]).astype(np.uint8)
    back, _ = read_video(write_video(tmp_path / "b.mp4", frames, fps=30, quality="high"))
    assert back.shape == frames.shape
    assert np.abs(back.astype(int) - frames).mean() < 2.0


def test_video_errors_leave_nothing(tmp_path):
    with pytest.raises(AnchorDreamError, match="uint8"):
        write_video(tmp_path / "c.mp4", clip().astype(np.float32), fps=10)
    with pytest.raises(AnchorDreamError, match="even frame sizes"):
        write_video(tmp_path / "c.mp4", clip(h=23), fps=10, quality="compatible")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(AnchorDreamError, match="video not found"):
        read_video(tmp_path / "missing.mp4")


def test_contact_sheet(tmp_path):
    from PIL import Image

    path = contact_sheet(clip(t=30), tmp_path / "sheet.png", columns=4, max_frames=8, title="x")
    image = Image.open(path)
    assert image.size == (4 * 32, 2 * 24 + 18)
