"""What every trajectory operator receives and must return.

An operator is built by its factory with its validated parameters and called as
``op(trajectories, context) -> trajectories``. It draws randomness only from
``context.rng`` (so the same seed gives the same output), records its parameters with
``Trajectory.with_step`` and may drop a trajectory by recording a reason in
``context.rejections``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..trajectory import Trajectory


@dataclass
class ExpandContext:
    rng: np.random.Generator
    embodiment: Any = None
    rejections: Counter = field(default_factory=Counter)

    def reject(self, reason: str) -> None:
        self.rejections[reason] += 1


class Operator(Protocol):
    name: str

    def __call__(self, trajectories: list[Trajectory], context: ExpandContext) -> list[Trajectory]: ...
