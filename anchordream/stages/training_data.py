"""Training pairs: each seed demo's real camera videos beside a robot-only render of it.

For every seed episode the reader's real videos (``seed.params.cameras`` maps each camera to
its video feature) are paired with a render of the same joint trajectory from the same
cameras at the videos' size (intrinsics scaled with the image), both tiled by the run's
layout, with the run's prompt and the trajectory features from the run's embodiment. This is
what a trainer fine-tunes on; the renderer is the manifest's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..camera import CameraSpec
from ..errors import AnchorDreamError
from ..generation import trajectory_features
from ..plugins import get_manager
from ..tiling import tile
from .seeds import read_seed_videos, read_seeds_report


@dataclass
class TrainingEpisode:
    """One seed episode, tiled: real frames and the render, (T, H, W, 3) uint8 each."""

    id: str
    real: np.ndarray
    render: np.ndarray
    features: np.ndarray   # (T, 8) trajectory features (generation.features)
    prompt: str
    fps: float


def scaled_camera(camera: CameraSpec, height: int, width: int) -> CameraSpec:
    """``camera`` at another image size: intrinsics scaled with the image."""
    if (camera.height, camera.width) == (height, width):
        return camera
    sx, sy = width / camera.width, height / camera.height
    K = camera.K.copy()
    K[0] *= sx
    K[1] *= sy
    K[2] = (0, 0, 1)
    return dataclasses.replace(camera, width=width, height=height, K=K)


def training_pairs(run) -> list[TrainingEpisode]:
    """Every seed episode of ``run`` as a (real, render) pair, tiled alike."""
    m = run.manifest
    seeds, cleaning = read_seeds_report(run)
    videos = read_seed_videos(run, [c.name for c in run.cameras])
    videos = [videos[i] for i in cleaning.kept]   # the seeds cleaning left out have no pair
    renderer = get_manager().create("renderer", m.render.renderer, run.embodiment, **m.render.params)
    out = []
    try:
        for traj, views in zip(seeds, videos):
            real = [views[c.name] for c in run.cameras]
            sizes = {v.shape[1:3] for v in real}
            if len(sizes) != 1:
                raise AnchorDreamError(f"episode {traj.id}: the camera videos have different sizes {sorted(sizes)}; "
                                       "the views share one frame: record (or resize) them alike")
            height, width = real[0].shape[1:3]
            rendered = renderer.render(traj, [scaled_camera(c, height, width) for c in run.cameras])
            layout = run.layout_for(height, width)
            out.append(TrainingEpisode(traj.id, tile(real, layout), tile([rendered[c.name].rgb for c in run.cameras], layout),
                                       trajectory_features(traj, run.embodiment), run.prompt(traj), traj.fps))
    finally:
        renderer.close()
    fps = {e.fps for e in out}
    if len(fps) > 1:
        raise AnchorDreamError(f"seed episodes have different frame rates {sorted(fps)}; train on one rate")
    return out
