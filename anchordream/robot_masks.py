"""The render's robot masks on disk, beside its video.

A robot-only video cannot give its mask back: the render is lossy (mp4) and a dark link is
as black as the background. The render stage keeps the mask itself, per frame and with the
views tiled like the video, in ``renders/masks/<id>.safetensors``: bit-packed and
zlib-compressed (a mask is mostly runs of one value: a Lift render's, scaled to a 189-frame
2x2 tiling of 480x640 views, 29 MB packed, is 0.13 MB so), with its shape. The consistency score reads it
to ask whether a generated video shows the robot where the render drew it.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np

from . import atomic
from .errors import AnchorDreamError

FOLDER = "masks"


def mask_path(renders: Path, trajectory_id: str) -> Path:
    """Where the render stage keeps the mask of ``trajectory_id``'s render (``renders/masks/<id>.safetensors``)."""
    return Path(renders) / FOLDER / f"{trajectory_id}.safetensors"


def write_mask(path: str | Path, mask: np.ndarray) -> Path:
    """Write a (T, H, W) bool mask atomically; returns the path."""
    from safetensors.numpy import save_file

    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 3:
        raise AnchorDreamError(f"a robot mask is (T, H, W), got shape {mask.shape}")
    packed = np.frombuffer(zlib.compress(np.packbits(mask, axis=None).tobytes(), 6), dtype=np.uint8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic.replacing(path) as tmp:
        save_file({"packed": packed.copy(), "shape": np.asarray(mask.shape, np.int64)}, str(tmp))
    return path


def read_mask(path: str | Path) -> np.ndarray:
    """The (T, H, W) bool mask :func:`write_mask` wrote."""
    from safetensors.numpy import load_file

    path = Path(path)
    if not path.is_file():
        raise AnchorDreamError(f"no robot mask at {path} (renders made before masks were kept have none); render "
                               "again: `anchordream render MANIFEST`")
    arrays = load_file(str(path))
    shape = tuple(int(n) for n in arrays["shape"])
    bits = np.frombuffer(zlib.decompress(arrays["packed"].tobytes()), dtype=np.uint8)
    return np.unpackbits(bits, count=int(np.prod(shape))).astype(bool).reshape(shape)
