"""``map_with_state``, as the generate stage uses it, is the same for serial, process and ray:
results in the order of the items, ``on_result`` once per item, one state per worker."""

from __future__ import annotations

import operator
import os

import pytest

from anchordream.executors import ProcessExecutor, SerialExecutor, map_with_state


@pytest.fixture(params=["serial", "process", "ray"])
def executor(request):
    if request.param == "serial":
        return SerialExecutor(), 1
    if request.param == "process":
        return ProcessExecutor(workers=2, model_workers=2), 2
    request.getfixturevalue("local_ray")
    from anchordream_ray.executor import RayExecutor

    return RayExecutor(actors=2), 2


def test_map_with_state_is_the_same_for_every_executor(executor):
    executor, workers = executor
    seen: list[int] = []
    items = list(range(6))
    # state: the worker's pid, built once per worker; result: pid + item
    results = executor.map_with_state(os.getpid, operator.add, items, "jobs", on_result=lambda i, r: seen.append(i))
    pids = {r - i for r, i in zip(results, items, strict=True)}
    assert sorted(seen) == items and 1 <= len(pids) <= workers
    assert executor.map_with_state(os.getpid, operator.add, [], "jobs") == []


def test_an_executor_without_map_with_state_builds_the_state_here():
    class OnlyMap:
        def map(self, fn, items, description="jobs"):
            return [fn(i) for i in items]

    assert map_with_state(OnlyMap(), os.getpid, operator.add, [0, 1]) == [os.getpid(), os.getpid() + 1]
