"""Where a demo's gripper closes (a grasp) and opens again (a release), debounced.

The opening is normalised by the demo's own stroke (the range it uses), so a gripper that
closes on a 4 cm cube and one that closes fully count alike: closed below ``close_at`` of the
stroke, open again above ``open_at``, each state held ``min_frames`` frames before it counts;
a stroke under ``min_stroke`` metres is no closing at all. The expansion's ``segment``
operator splits demos at these events; the renderer's key-state ghost
(:mod:`anchordream.key_state_ghost`) draws the robot at the next one.
"""

from __future__ import annotations

import numpy as np

#: the defaults of ``segment``'s parameters, for callers that have none of their own
CLOSE_AT, OPEN_AT, MIN_FRAMES, MIN_STROKE = 0.4, 0.6, 3, 0.005


def gripper_events(opening: np.ndarray, close_at: float = CLOSE_AT, open_at: float = OPEN_AT,
                   min_frames: int = MIN_FRAMES, min_stroke: float = MIN_STROKE) -> list[tuple[int, str]]:
    """(frame, "grasp" | "release") where the debounced gripper state changes."""
    opening = np.asarray(opening, dtype=np.float64)
    lo, hi = float(opening.min()), float(opening.max())
    if hi - lo < min_stroke:
        return []
    level = (opening - lo) / (hi - lo)
    state = "open" if level[0] >= close_at else "closed"
    events: list[tuple[int, str]] = []
    candidate, since = None, 0
    for t, v in enumerate(level):
        target = "closed" if (state == "open" and v < close_at) else \
                 "open" if (state == "closed" and v > open_at) else None
        if target is None:
            candidate = None
            continue
        if candidate != target:
            candidate, since = target, t
        if t - since + 1 >= min_frames:
            events.append((since, "grasp" if target == "closed" else "release"))
            state, candidate = target, None
    return events
