"""Progress on long work, on stderr so that stdout stays machine-readable: a live bar on a
terminal; where stderr is a log file (a background run, ``> run.log 2>&1``), a plain line at
most every ``ANCHORDREAM_PROGRESS_EVERY`` seconds (60) with what is done, the time elapsed and
about how long is left, since a bar cannot be drawn there. ``ANCHORDREAM_PROGRESS=0`` silences both."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TextIO

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

_console = Console(stderr=True)


def progress_wanted() -> bool:
    return os.environ.get("ANCHORDREAM_PROGRESS", "1") != "0"


def progress_enabled() -> bool:
    """Whether a live bar can be drawn: progress wanted and stderr a terminal."""
    return progress_wanted() and sys.stderr.isatty()


def line_interval() -> float:
    return float(os.environ.get("ANCHORDREAM_PROGRESS_EVERY", "60"))


def duration(seconds: float) -> str:
    """``42 s``, ``3 min 05 s``, ``1 h 02 min``."""
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


class ProgressLines:
    """Long work reported as plain lines: one at most every ``every`` seconds, so work shorter
    than that prints nothing, and a last line when it ends if any was printed. ``done``: units
    already done before this sitting (a resumed training); the time left is estimated from this
    sitting's rate."""

    def __init__(self, description: str, total: int | None, *, done: int = 0, every: float | None = None,
                 stream: TextIO | None = None, clock: Callable[[], float] = time.monotonic):
        self.description, self.total, self.done, self.start_done = description, total, done, done
        self.every = line_interval() if every is None else every
        self.stream, self.clock = stream, clock
        self.started = self.last = clock()
        self.printed = False

    def advance(self, n: int = 1, note: str = "") -> None:
        self.done += n
        now = self.clock()
        if now - self.last >= self.every:
            self.last = now
            self._write(self.line(now) + note)

    def line(self, now: float) -> str:
        elapsed = now - self.started
        text = f"{self.description}: {self.done}" + (f"/{self.total} ({self.done / self.total:.0%})" if self.total else "")
        text += f", {duration(elapsed)} elapsed"
        rate = (self.done - self.start_done) / elapsed if elapsed > 0 else 0.0
        if self.total and rate > 0 and self.done < self.total:
            text += f", about {duration((self.total - self.done) / rate)} left"
        return text

    def close(self, note: str = "") -> None:
        if self.printed:
            self._write(f"{self.description}: {self.done}" + (f"/{self.total}" if self.total else "")
                        + f" in {duration(self.clock() - self.started)}" + note)

    def _write(self, text: str) -> None:
        stream = self.stream or sys.stderr
        print(text, file=stream, flush=True)
        self.printed = True


@contextmanager
def progress_bar(description: str, total: int | None) -> Iterator[Callable[[int], None]]:
    """Yield ``advance(n=1)``: a live bar on a terminal, plain lines in a log file, nothing when
    progress is off."""
    if not progress_wanted():
        yield lambda n=1: None
        return
    if not sys.stderr.isatty():
        lines = ProgressLines(description, total)
        try:
            yield lambda n=1: lines.advance(n)
        finally:
            lines.close()
        return
    with Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
        TimeElapsedColumn(), TimeRemainingColumn(), console=_console, transient=False,
    ) as progress:
        task = progress.add_task(description, total=total)
        yield lambda n=1: progress.advance(task, n)
