"""What every trajectory operator receives and must return.

An operator is built by its factory with its validated parameters and called as
``op(trajectories, context) -> trajectories``. It draws randomness only from
``context.rng`` (so the same seed gives the same output), records its parameters with
``Trajectory.with_step`` and drops a trajectory by leaving it out of its result and calling
``context.reject(reason)``. Things the user should know but that are not errors (a
segmentation fallback) go to ``context.note(message)``; the expansion report lists them.

Operators that plan motion in Cartesian space (``perturb_keystates``, ``recombine``,
``stitch``) write ``Trajectory.ee_path`` and leave ``joints`` as the IK warm start; ``ik``
turns the path into joints. ``context.embodiment`` is the built embodiment (FK, IK, limits,
collision checks) and ``context.seeds`` the segmented seed demos (``recombine`` draws from
them).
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
    seeds: list[Trajectory] = field(default_factory=list)
    rejections: Counter = field(default_factory=Counter)
    notes: list[str] = field(default_factory=list)
    #: seconds spent per operator name, summed over calls (the benchmark reads this)
    timings: Counter = field(default_factory=Counter)
    #: what operators did that the report counts (``retime``: segments retimed, seconds added)
    counts: Counter = field(default_factory=Counter)

    def reject(self, reason: str) -> None:
        self.rejections[reason] += 1

    def count(self, what: str, amount: float = 1) -> None:
        self.counts[what] += amount

    def note(self, message: str) -> None:
        if message not in self.notes:
            self.notes.append(message)

    def require_embodiment(self, operator: str) -> Any:
        from ..errors import AnchorDreamError

        if self.embodiment is None:
            raise AnchorDreamError(f"operator {operator!r} needs an embodiment (FK/IK); "
                                   "build the context with embodiment=anchordream.embodiment(name)")
        return self.embodiment


class Operator(Protocol):
    name: str

    def __call__(self, trajectories: list[Trajectory], context: ExpandContext) -> list[Trajectory]: ...
