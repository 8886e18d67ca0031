"""How well a generated video matches the simulator's truth of the same trajectory.

Two questions, asked frame by frame of a generated video against the truth video that
:mod:`.replay` recorded for the same (expanded) trajectory:

- **Is the object where the motion needs it?** The object's pixel centroid: in the truth from
  robosuite's own segmentation, in a generated frame from a colour detector
  (:class:`ColourDetector`, whose agreement with the segmentation is itself measured on truth
  frames). The error is reported in pixels and in centimetres on a horizontal plane through
  the calibrated camera (:func:`pixel_to_plane`: both centroids' rays meet the plane of the
  object's centre at rest). A frame whose object is not found has an infinite error: a median
  over frames is then honest about frames that lost the object.
- **Is the robot where the render put it?** PSNR inside the render's robot mask, and over the
  whole frame (SSIM alone is not enough: a still frame scores as well as a working model).

Everything here is numpy on uint8 frames (T, H, W, 3); nothing imports robosuite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from anchordream.camera import CameraSpec


@dataclass(frozen=True)
class ColourDetector:
    """Pixels of one saturated colour (red by default: robosuite Lift's cube): ``channel`` exceeds
    both others by ``margin`` and is at least ``floor``; the largest 8-connected blob of at least
    ``min_pixels`` is the object."""

    channel: int = 0
    margin: int = 40
    floor: int = 70
    min_pixels: int = 3

    def mask(self, frames: np.ndarray) -> np.ndarray:
        """(..., H, W) bool: the colour's pixels."""
        f = np.asarray(frames).astype(np.int16)
        c = f[..., self.channel]
        others = np.delete(f, self.channel, axis=-1).max(axis=-1)
        return (c >= self.floor) & (c - others >= self.margin)

    def blob(self, frame: np.ndarray) -> np.ndarray:
        """(H, W) bool: the largest blob of the colour in one frame (all False when none is big enough)."""
        from scipy import ndimage

        mask = self.mask(frame)
        labels, n = ndimage.label(mask, structure=np.ones((3, 3), bool))
        if n == 0:
            return np.zeros_like(mask)
        sizes = np.bincount(labels.ravel())[1:]
        best = int(np.argmax(sizes))
        return labels == best + 1 if sizes[best] >= self.min_pixels else np.zeros_like(mask)

    def centroids(self, frames: np.ndarray) -> np.ndarray:
        """(T, 2) pixel centroids (x, y) of the object in each frame; NaN where it is not found."""
        return np.stack([centroid(self.blob(f)) for f in frames])


def centroid(mask: np.ndarray) -> np.ndarray:
    """(x, y) mean pixel of a bool mask (integer pixel centres, OpenCV); NaN when empty."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return np.array([np.nan, np.nan])
    return np.array([xs.mean(), ys.mean()])


def label_centroids(labels: np.ndarray, label: int, min_pixels: int = 1) -> np.ndarray:
    """(T, 2) centroids of ``label`` in segmentation label images (T, H, W); NaN where absent."""
    out = np.full((len(labels), 2), np.nan)
    for t, frame in enumerate(labels):
        mask = frame == label
        if mask.sum() >= min_pixels:
            out[t] = centroid(mask)
    return out


def pixel_to_plane(camera: CameraSpec, uv: np.ndarray, z: float) -> np.ndarray:
    """Base-frame points (N, 3) where the rays through pixels ``uv`` (N, 2) meet the plane at
    height ``z`` (base frame); NaN for NaN pixels or rays that never reach it."""
    uv = np.atleast_2d(np.asarray(uv, dtype=np.float64))
    T = camera.world_pose()
    rays = np.c_[(uv[:, 0] - camera.cx) / camera.fx, (uv[:, 1] - camera.cy) / camera.fy, np.ones(len(uv))]
    d = rays @ T[:3, :3].T
    o = T[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (z - o[2]) / d[:, 2]
    s = np.where(s > 0, s, np.nan)
    return o + s[:, None] * d


def position_errors(camera: CameraSpec, truth_uv: np.ndarray, generated_uv: np.ndarray,
                    z: float) -> tuple[np.ndarray, np.ndarray]:
    """Per frame: pixel distance and metric distance (metres, on the plane at ``z``) between the
    truth's and the generated object's centroids; +inf where the generated object is not found,
    NaN where the truth has none (the object out of view: not scored)."""
    truth_uv, generated_uv = np.asarray(truth_uv, float), np.asarray(generated_uv, float)
    pixels = np.linalg.norm(truth_uv - generated_uv, axis=1)
    metres = np.linalg.norm(pixel_to_plane(camera, truth_uv, z)[:, :2] - pixel_to_plane(camera, generated_uv, z)[:, :2],
                            axis=1)
    lost = np.isnan(generated_uv).any(axis=1) & ~np.isnan(truth_uv).any(axis=1)
    pixels[lost] = np.inf
    metres[lost] = np.inf
    return pixels, metres


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """PSNR (dB, peak 255) of uint8 images over all pixels, or over ``mask`` (..., H, W) only;
    NaN for an empty mask, +inf for identical pixels."""
    diff = (np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2
    if mask is not None:
        mask = np.asarray(mask, bool)
        if not mask.any():
            return float("nan")
        diff = diff[mask]
    mse = float(diff.mean())
    return float("inf") if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)


def framewise_psnr(a: np.ndarray, b: np.ndarray, masks: np.ndarray | None = None) -> np.ndarray:
    """(T,) PSNR per frame of two videos (T, H, W, 3), inside ``masks`` (T, H, W) when given."""
    return np.array([psnr(x, y, None if masks is None else m) for x, y, m in
                     zip(a, b, masks if masks is not None else [None] * len(a))])


def blurred_to_blocks(frames: np.ndarray, side: int) -> np.ndarray:
    """Video (T, H, W, 3) uint8 averaged over ``side`` x ``side`` blocks (edge blocks padded with
    the border) and spread back over the pixels bilinearly, pixel centres aligned: the truth at a
    model's token size, what a model that gets each token's mean colour right and nothing finer
    would paint. ``side`` 1 gives the frames back."""
    from scipy import ndimage

    frames = np.asarray(frames)
    if side < 1:
        raise ValueError(f"block side must be at least 1, got {side}")
    if side == 1:
        return frames.copy()
    t, h, w, c = frames.shape
    padded = np.pad(frames.astype(np.float64), ((0, 0), (0, -h % side), (0, -w % side), (0, 0)), mode="edge")
    blocks = padded.reshape(t, padded.shape[1] // side, side, padded.shape[2] // side, side, c).mean(axis=(2, 4))
    spread = ndimage.zoom(blocks, (1, side, side, 1), order=1, mode="nearest", grid_mode=True)
    return np.clip(np.rint(spread[:, :h, :w]), 0, 255).astype(np.uint8)


def median_finite_aware(values: np.ndarray) -> float:
    """The median of the scored values (NaN dropped), +inf counted as the largest."""
    values = np.asarray(values, float)
    values = values[~np.isnan(values)]
    return float(np.median(values)) if len(values) else float("nan")


#: the frames an object's error is reported at: before any contact, the grasp, the last
MOMENTS = ("first", "grasp", "end")


def moment_frames(trajectory, length: int) -> dict[str, int]:
    """The frames of :data:`MOMENTS` in a video of ``length`` frames of ``trajectory``: 0, its
    first key state's (the grasp; the middle when it has none), the last."""
    grasp = trajectory.key_states[0].frame if trajectory.key_states else len(trajectory) // 2
    return {"first": 0, "grasp": min(grasp, length - 1), "end": length - 1}


def cube_errors(camera: CameraSpec, truth: dict, generated: np.ndarray, trajectory,
                detector: ColourDetector | None = None) -> dict:
    """One generated video's object against its truth episode (:func:`anchordream_robosuite.replay.read_truth`'s
    entry: ``labels``, ``cube_label``, ``cube_positions``): per frame the pixel and metric error
    (``px``, ``cm``; :func:`position_errors`, on the plane of the cube's centre at rest, +inf where
    the generated cube is lost), the error at each of :data:`MOMENTS` (``first_px``, ``first_cm``, ...),
    and ``found``, the share of frames where the detector sees the object. Both videos are cut
    to the shorter."""
    detector = detector or ColourDetector()
    length = min(len(generated), len(truth["labels"]))
    truth_uv = label_centroids(truth["labels"][:length], truth["cube_label"])
    gen_uv = detector.centroids(generated[:length])
    pixels, metres = position_errors(camera, truth_uv, gen_uv, float(truth["cube_positions"][0][2]))
    out = {"px": pixels, "cm": metres * 100, "found": float(np.mean(~np.isnan(gen_uv).any(axis=1)))}
    for moment, frame in moment_frames(trajectory, length).items():
        out[f"{moment}_px"], out[f"{moment}_cm"] = float(pixels[frame]), float(metres[frame] * 100)
    return out
