"""The key-state ghost: the robot at its next grasp or release, drawn faintly into each render frame.

A robot-only render says where the robot is at each frame, but not where it will next touch
something: in the frames before a grasp nothing in them marks where the object waits, and a
video model must read that from the trajectory tokens (the paper's global conditioning),
which a model trained from scratch on a few dozen seeds barely learns to do (issue 22's
probes). The ghost gives the same information in the form the render already gives the rest:
in every frame before an event (:func:`anchordream.gripper.gripper_events` on the trajectory's
own openings), where the robot is not, the robot as it is at that event is drawn in blue at
``brightness`` of its grey level. Pixel-aligned with the object it will touch, a ghost asks a
model to paint the object under it: a local rule rather than a mapping from metres to pixels.
From the last event on there is no ghost. The robot mask stays the robot's own: the ghost is
not the robot.
"""

from __future__ import annotations

import numpy as np

from .gripper import gripper_events


def next_event_frames(opening: np.ndarray) -> np.ndarray:
    """(T,) per frame, the frame of the next gripper event after it (-1 from the last event on)."""
    frames = np.full(len(opening), -1, dtype=np.int64)
    for event, _ in reversed(gripper_events(opening)):
        frames[:event] = event
    return frames


def draw_ghost(rgb: np.ndarray, mask: np.ndarray, next_frames: np.ndarray, brightness: float,
               background: np.ndarray) -> None:
    """Draw the ghost into ``rgb`` (T, H, W, 3) uint8 in place, from the render itself: frame
    ``next_frames[t]``'s robot (``mask``) where frame t's robot is not."""
    if not 0 < brightness <= 1:
        raise ValueError(f"ghost brightness must be in (0, 1], got {brightness}")
    background = np.asarray(background, dtype=np.float32)
    for t, k in enumerate(next_frames):
        if k < 0:
            continue
        where = mask[k] & ~mask[t]
        grey = rgb[k][where].astype(np.float32).mean(axis=1)
        ghost = (1 - brightness) * background + brightness * np.stack(
            [np.zeros_like(grey), np.zeros_like(grey), grey], axis=1)
        rgb[t][where] = np.clip(np.rint(ghost), 0, 255).astype(np.uint8)
