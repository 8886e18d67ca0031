"""Keep the process's CPU scheduling as it was while LeRobot encodes videos.

LeRobot encodes with SVT-AV1 (PyAV's ``libsvtav1``). Run as root (a Docker container, a
cloud VM's default user), SVT-AV1 3.0 switches the thread that opens an encoder to the
real-time policy ``SCHED_FIFO`` at priority 99 and leaves it there (it prints "Failed to set
thread priority" for its own threads). From then on the process, and every process it
starts (they inherit the policy), preempts everything else on the machine. Seen on a 2-core
machine: a synthesize run started by a process that had written a dataset ran SCHED_FIFO 99,
and a policy rollout beside it took 58 s for an episode that takes 5-7 s otherwise; ``chrt
-p`` on a process encoding one AV1 video with PyAV says ``SCHED_OTHER`` before, ``SCHED_FIFO``
after.

:func:`restore` puts back, for every thread of this process, the policy it had when the
:class:`KeepScheduling` was made (a thread started since: the policy the process had);
the writer calls it after each saved episode. Off Linux (no ``sched_setscheduler``) it does
nothing.
"""

from __future__ import annotations

import os
from pathlib import Path

REALTIME = tuple(getattr(os, name) for name in ("SCHED_FIFO", "SCHED_RR") if hasattr(os, name))


def _threads() -> list[int]:
    try:
        return [int(p.name) for p in Path("/proc/self/task").iterdir()]
    except OSError:
        return [0]


def _policy(tid: int) -> tuple[int, int] | None:
    try:
        return os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority
    except OSError:   # the thread has ended
        return None


class KeepScheduling:
    """The threads' scheduling now, to put back with :meth:`restore`."""

    def __init__(self) -> None:
        self.supported = hasattr(os, "sched_setscheduler") and hasattr(os, "sched_getscheduler")
        self.before: dict[int, tuple[int, int]] = {}
        self.default = (0, 0)
        if self.supported:
            self.default = _policy(0) or (getattr(os, "SCHED_OTHER", 0), 0)
            self.before = {tid: p for tid in _threads() if (p := _policy(tid)) is not None}

    def restore(self) -> list[int]:
        """Threads moved to a real-time policy since, moved back; returns their ids."""
        if not self.supported:
            return []
        moved = []
        for tid in _threads():
            now = _policy(tid)
            if now is None or now[0] not in REALTIME:
                continue
            policy, priority = self.before.get(tid, self.default)
            if policy in REALTIME:
                continue   # it was real-time before: someone chose it
            try:
                os.sched_setscheduler(tid, policy, os.sched_param(priority))
                moved.append(tid)
            except OSError:
                pass
        return moved


def leave_realtime() -> list[int]:
    """Every thread of this process on a real-time policy moved to the normal one (``SCHED_OTHER``);
    returns their ids. For a process that encoded with LeRobot directly (a test recording a
    dataset as ``lerobot-record`` does)."""
    if not hasattr(os, "sched_setscheduler"):
        return []
    moved = []
    for tid in _threads():
        now = _policy(tid)
        if now is not None and now[0] in REALTIME:
            try:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                moved.append(tid)
            except OSError:
                pass
    return moved
