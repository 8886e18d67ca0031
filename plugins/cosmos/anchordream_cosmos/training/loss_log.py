"""The loss as people read it: ``loss.json``, ``loss.png`` and a progress bar with the latest loss."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from anchordream import atomic
from anchordream.progress import ProgressLines, progress_enabled, progress_wanted


def write_loss_log(trainer) -> None:
    log = trainer.log()
    atomic.write_json(trainer.output / "loss.json", log)
    plot_losses(log["loss"], trainer.output / "loss.png")


def plot_losses(losses: list[float], path: Path) -> Path:
    """Loss per step and its running mean, as a PNG (written beside, then renamed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.arange(1, len(losses) + 1)
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(steps, losses, lw=0.8, alpha=0.5, label="loss")
    span = max(1, len(losses) // 20)
    mean = np.convolve(losses, np.ones(span) / span, mode="valid")
    ax.plot(steps[span - 1:], mean, lw=1.6, label=f"mean of {span}")
    ax.set_xlabel("step")
    ax.set_ylabel("velocity MSE")
    ax.set_yscale("log")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic.replacing(path, suffix=".png") as tmp:
        fig.savefig(tmp)
    plt.close(fig)
    return path


class LossProgress:
    """Training progress with the latest loss: a live bar on a terminal, a plain line now and then
    in a log file (``anchordream.progress``); silent when progress is off, or not ``show`` (the
    processes other than the main one of a data parallel run)."""

    def __init__(self, total: int, done: int, show: bool = True):
        self.total, self.done, self.show, self.progress, self.lines = total, done, show, None, None
        self.loss = float("nan")

    def __enter__(self) -> LossProgress:
        if self.show and progress_enabled():
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.progress = Progress(TextColumn("training"), BarColumn(), MofNCompleteColumn(),
                                     TextColumn("loss {task.fields[loss]}"), TimeRemainingColumn(),
                                     console=Console(stderr=True))
            self.progress.start()
            self.task = self.progress.add_task("training", total=self.total, completed=self.done, loss="-")
        elif self.show and progress_wanted():
            self.lines = ProgressLines("training", self.total, done=self.done)
        return self

    def advance(self, loss: float) -> None:
        self.loss = loss
        if self.progress is not None:
            self.progress.update(self.task, advance=1, loss=f"{loss:.4f}")
        elif self.lines is not None:
            self.lines.advance(1, note=f", loss {loss:.4f}")

    def __exit__(self, *exc) -> None:
        if self.progress is not None:
            self.progress.stop()
        elif self.lines is not None:
            self.lines.close(note=f", last loss {self.loss:.4f}")
