"""Executors run independent jobs (one per trajectory) and return results in order."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from .progress import progress_bar


class SerialExecutor:
    """Runs jobs one after the other in this process (debugging, profiling)."""

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")

    workers = 1

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any], description: str = "jobs") -> list:
        items = list(items)
        results = []
        with progress_bar(description, total=len(items)) as advance:
            for item in items:
                results.append(fn(item))
                advance()
        return results


class ProcessExecutor:
    """Runs jobs in a pool of worker processes (spawned, so GL and torch state stay clean)."""

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")
        workers: int | None = Field(None, ge=1, description="processes; CPU count if omitted")
        start_method: str = Field("spawn", pattern="^(spawn|forkserver|fork)$")

    def __init__(self, workers: int | None = None, start_method: str = "spawn"):
        self.workers = workers or os.cpu_count() or 1
        self.start_method = start_method

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], description: str = "jobs") -> list:
        items = list(items)
        if self.workers == 1 or len(items) <= 1:
            return SerialExecutor().map(fn, items, description)
        import multiprocessing

        ctx = multiprocessing.get_context(self.start_method)
        results: list[Any] = [None] * len(items)
        with ProcessPoolExecutor(max_workers=min(self.workers, len(items)), mp_context=ctx) as pool, \
                progress_bar(description, total=len(items)) as advance:
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
            for future in as_completed(futures):
                results[futures[future]] = future.result()
                advance()
        return results
