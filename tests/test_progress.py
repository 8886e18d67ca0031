"""Progress where stderr is a log file (a background run): plain lines now and then, with what is
done, the time elapsed and the time left; nothing for short work; nothing with progress off."""

from __future__ import annotations

import io

from anchordream import progress
from anchordream.progress import ProgressLines, duration


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_lines_come_at_most_every_interval_with_the_time_left():
    clock, out = Clock(), io.StringIO()
    lines = ProgressLines("training", 100, every=60, stream=out, clock=clock)
    for _ in range(100):
        clock.now += 2.0            # 2 s a step: a line every 30 steps
        lines.advance(1, note=", loss 0.5")
    lines.close()
    printed = out.getvalue().splitlines()
    assert printed == ["training: 30/100 (30%), 1 min 00 s elapsed, about 2 min 20 s left, loss 0.5",
                       "training: 60/100 (60%), 2 min 00 s elapsed, about 1 min 20 s left, loss 0.5",
                       "training: 90/100 (90%), 3 min 00 s elapsed, about 20 s left, loss 0.5",
                       "training: 100/100 in 3 min 20 s"]


def test_a_resumed_run_estimates_from_this_sittings_rate():
    clock, out = Clock(), io.StringIO()
    lines = ProgressLines("training", 2000, done=1500, every=10, stream=out, clock=clock)
    for _ in range(10):
        clock.now += 1.0
        lines.advance()
    assert out.getvalue().strip() == "training: 1510/2000 (76%), 10 s elapsed, about 8 min 10 s left"


def test_short_work_prints_nothing_and_no_total_prints_a_count():
    clock, out = Clock(), io.StringIO()
    lines = ProgressLines("synthesizing", 3, every=60, stream=out, clock=clock)
    for _ in range(3):
        clock.now += 5
        lines.advance()
    lines.close()
    assert out.getvalue() == ""
    counted = ProgressLines("training the segmenter", None, every=1, stream=out, clock=clock)
    clock.now += 2
    counted.advance(7)
    assert out.getvalue().strip() == "training the segmenter: 7, 2 s elapsed"
    assert (duration(59.4), duration(61), duration(3725)) == ("59 s", "1 min 01 s", "1 h 02 min")


def test_progress_bar_writes_lines_to_a_log_and_nothing_when_off(monkeypatch, capsys):
    monkeypatch.delenv("ANCHORDREAM_PROGRESS", raising=False)   # CI runs with it 0
    monkeypatch.setenv("ANCHORDREAM_PROGRESS_EVERY", "0")
    with progress.progress_bar("rendering", 2) as advance:   # pytest's stderr is not a terminal
        advance()
        advance()
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("rendering: 1/2 (50%), ") and err[-1].startswith("rendering: 2/2 in ")
    monkeypatch.setenv("ANCHORDREAM_PROGRESS", "0")
    with progress.progress_bar("rendering", 2) as advance:
        advance()
    assert capsys.readouterr().err == ""
