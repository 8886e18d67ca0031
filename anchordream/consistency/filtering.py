"""The filter: only the episodes whose consistency score reaches ``consistency.min_score``
go into the dataset; the others are listed with their scores and why they were left out."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import AnchorDreamError


@dataclass
class Selection:
    """Decides, episode by episode, which to keep; remembers those it drops.

    ``index``: the generate stage's index (``generated/index.json``: per trajectory id, its
    entry with ``consistency``), read as each episode is reached, so it may still be filling
    while the write stage streams behind the generate stage.
    """

    min_score: float
    index: Mapping[str, dict[str, Any]]
    dropped: list[dict[str, Any]] = field(default_factory=list)

    def keeps(self, trajectory_id: str) -> bool:
        score = self.index.get(trajectory_id, {}).get("consistency", {}).get("score")
        if score is None:
            raise AnchorDreamError(f"the video of {trajectory_id} has no consistency score in generated/index.json; "
                                   "run the generate stage again with consistency.segmenter set (or remove "
                                   "consistency.min_score)")
        if score >= self.min_score:
            return True
        self.dropped.append({"id": trajectory_id, "score": score,
                             "reason": f"consistency score {score:.3f} < min_score {self.min_score:g}"})
        return False

    def summary(self, shown: int = 5) -> str:
        """One line: how many were dropped and which (the lowest scores first)."""
        if not self.dropped:
            return f"none dropped (every score >= {self.min_score:g})"
        worst = sorted(self.dropped, key=lambda d: d["score"])
        listed = ", ".join(f"{d['id']} ({d['score']:.3f})" for d in worst[:shown])
        more = f" and {len(worst) - shown} more" if len(worst) > shown else ""
        return f"{len(worst)} dropped with consistency score < {self.min_score:g}: {listed}{more}"
