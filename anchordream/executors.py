"""Executors run independent jobs (one per trajectory) and return results in order.

Every executor has ``map(fn, items, description)``: ``fn(item)`` per item, results in the
order of ``items``, one progress bar over all jobs. Executors may also offer
``map_with_state(factory, fn, items, description, on_result=None)``: each worker builds
``factory()`` once (a model: the generate stage's backbone) and runs ``fn(state, item)``
for the items it gets; ``on_result(i, result)`` is called in this process as each item
finishes, in the order they finish (the generate stage records each video there, so a run
that is stopped resumes where it was). :func:`map_with_state` falls back to building the
state once in this process for an executor without it.

The workers of :class:`ProcessExecutor` end with the process that started them: killed
(kill -9 included), stopped by SIGTERM or Ctrl-C, or failing on one job, it leaves no
worker running (each holds a model, 0.5 GB and more).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from .progress import progress_bar

_PR_SET_PDEATHSIG = 1


OnResult = Callable[[int, Any], None] | None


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

    def map_with_state(self, factory: Callable[[], Any], fn: Callable[[Any, Any], Any], items: Iterable[Any],
                       description: str = "jobs", on_result: OnResult = None) -> list:
        """``fn(state, item)`` per item, with ``state = factory()`` built once, here (if any item)."""
        items = list(items)
        if not items:
            return []
        state = factory()
        results = []
        with progress_bar(description, total=len(items)) as advance:
            for i, item in enumerate(items):
                results.append(fn(state, item))
                if on_result is not None:
                    on_result(i, results[-1])
                advance()
        return results


def map_with_state(executor: Any, factory: Callable[[], Any], fn: Callable[[Any, Any], Any], items: Iterable[Any],
                   description: str = "jobs", on_result: OnResult = None) -> list:
    """``executor.map_with_state(...)``, or, for an executor without it (a third party's that
    predates it), the state built once in this process and the items run here one by one."""
    method = getattr(executor, "map_with_state", None)
    if method is None:
        return SerialExecutor().map_with_state(factory, fn, items, description, on_result)
    return method(factory, fn, items, description, on_result=on_result)


class ProcessExecutor:
    """Runs jobs in a pool of worker processes (spawned, so GL and torch state stay clean)."""

    class Params(BaseModel):
        model_config = ConfigDict(extra="forbid")
        workers: int | None = Field(None, ge=1, description="processes; CPU count if omitted")
        start_method: str = Field("spawn", pattern="^(spawn|forkserver|fork)$")
        model_workers: int = Field(1, ge=1, description=(
            "processes that each hold a model (the generate stage's backbone); 1: the model is "
            "built once in this process, as one GPU wants"))

    def __init__(self, workers: int | None = None, start_method: str = "spawn", model_workers: int = 1):
        self.workers = workers or os.cpu_count() or 1
        self.start_method = start_method
        self.model_workers = model_workers

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], description: str = "jobs") -> list:
        items = list(items)
        if self.workers == 1 or len(items) <= 1:
            return SerialExecutor().map(fn, items, description)
        import multiprocessing

        results: list[Any] = [None] * len(items)
        pool = ProcessPoolExecutor(max_workers=min(self.workers, len(items)),
                                   mp_context=multiprocessing.get_context(self.start_method),
                                   initializer=end_with_parent, initargs=(os.getpid(),))
        try:
            with _sigterm_unwinds(), progress_bar(description, total=len(items)) as advance:
                futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
                for future in as_completed(futures):
                    results[futures[future]] = future.result()
                    advance()
        except BaseException:
            _stop(pool)
            raise
        pool.shutdown()
        return results

    def map_with_state(self, factory: Callable[[], Any], fn: Callable[[Any, Any], Any], items: Sequence[Any],
                       description: str = "jobs", on_result: OnResult = None) -> list:
        """``fn(state, item)`` per item in ``model_workers`` processes, each building
        ``state = factory()`` once, on its first item; with one, in this process."""
        items = list(items)
        if self.model_workers == 1 or len(items) <= 1:
            return SerialExecutor().map_with_state(factory, fn, items, description, on_result)
        import multiprocessing

        results: list[Any] = [None] * len(items)
        pool = ProcessPoolExecutor(max_workers=min(self.model_workers, len(items)),
                                   mp_context=multiprocessing.get_context(self.start_method),
                                   initializer=_start_stateful_worker, initargs=(os.getpid(), factory))
        try:
            with _sigterm_unwinds(), progress_bar(description, total=len(items)) as advance:
                futures = {pool.submit(_call_with_state, fn, item): i for i, item in enumerate(items)}
                for future in as_completed(futures):
                    i = futures[future]
                    results[i] = future.result()
                    if on_result is not None:
                        on_result(i, results[i])
                    advance()
        except BaseException:
            _stop(pool)
            raise
        pool.shutdown()
        return results


#: in a worker of ProcessExecutor.map_with_state: the factory, and the state once built
_worker_factory: Callable[[], Any] | None = None
_worker_state: list[Any] = []


def _start_stateful_worker(owner: int, factory: Callable[[], Any]) -> None:
    global _worker_factory
    end_with_parent(owner)
    _worker_factory = factory


def _call_with_state(fn: Callable[[Any, Any], Any], item: Any) -> Any:
    if not _worker_state:  # built on the first item, so that a failure is that job's error
        _worker_state.append(_worker_factory())
    return fn(_worker_state[0], item)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and kill the workers now, rather than wait for their jobs."""
    workers = list((pool._processes or {}).values())  # no public handle before Python 3.14's kill_workers()
    pool.shutdown(wait=False, cancel_futures=True)
    for worker in workers:
        worker.kill()
    for worker in workers:
        worker.join(timeout=5)


@contextmanager
def _sigterm_unwinds() -> Iterator[None]:
    """Make SIGTERM raise ``SystemExit(143)`` here, as Ctrl-C raises KeyboardInterrupt, so the
    run unwinds through its handlers: the pool stopped, temporaries removed, the output's lock
    released. Only where Python lets us (the main thread) and nobody else handles SIGTERM."""
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return

    def unwind(signum: int, frame: object) -> None:
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, unwind)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def end_with_parent(owner: int) -> None:
    """Worker initializer: end this worker when its parent ends (``owner``: the pool's process).

    On Linux the kernel sends SIGKILL when the parent dies (``PR_SET_PDEATHSIG``; not SIGTERM,
    which libraries may catch or ignore, and a worker has nothing to save: outputs are written
    atomically). A thread that sees the worker orphaned does the same elsewhere, a second later.
    """
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    parent = os.getppid()
    try:
        os.kill(owner, 0)
    except ProcessLookupError:
        os._exit(1)  # the owner died before the death signal was armed
    threading.Thread(target=_exit_when_orphaned, args=(parent,), name="end-with-parent", daemon=True).start()


def _exit_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(1)
    os._exit(1)
