"""The ray executor on a local Ray of 2 CPUs: results in order, errors as the job raised them,
the GPU check, and an actor killed in the middle of a job losing and duplicating nothing."""

from __future__ import annotations

import functools
import os
import sys
import threading
import time
from pathlib import Path

import pytest

from anchordream import atomic
from anchordream.errors import AnchorDreamError


@pytest.fixture(scope="module")
def executor(local_ray):
    from anchordream_ray.executor import RayExecutor
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import this test file
    return RayExecutor(actors=1)


def square(x: int) -> int:
    return x * x


def refuse(x: int) -> int:
    if x == 2:
        raise AnchorDreamError("item 2 is bad; fix it")
    return x


def test_map_returns_the_results_in_order_and_a_jobs_error_as_it_raised_it(executor):
    assert executor.map(square, range(7), description="squares") == [x * x for x in range(7)]
    assert executor.map(square, []) == []
    with pytest.raises(AnchorDreamError, match=r"^item 2 is bad; fix it$"):
        executor.map(refuse, range(4))


def test_map_with_state_builds_the_state_once_per_actor(executor):
    def job(state, x):
        return state, x, os.getpid()

    seen = []
    results = executor.map_with_state(functools.partial(str, "model"), job, range(5),
                                      on_result=lambda i, r: seen.append(i))
    assert [(s, x) for s, x, _ in results] == [("model", x) for x in range(5)]
    assert sorted(seen) == list(range(5)) and len({pid for _, _, pid in results}) == 1


def test_asking_for_a_gpu_the_cluster_lacks_is_one_line(local_ray):
    from anchordream_ray.executor import RayExecutor

    with pytest.raises(AnchorDreamError) as error:
        RayExecutor(num_gpus_per_actor=1).map_with_state(dict, lambda s, x: x, [1, 2])
    assert "\n" not in str(error.value) and "num_gpus_per_actor: 0" in str(error.value)
    with pytest.raises(AnchorDreamError, match="actors: 2 or fewer"):
        RayExecutor(actors=3, num_cpus_per_actor=1).map_with_state(dict, lambda s, x: x, [1, 2, 3])


def test_model_holding_actors_leave_every_cpu_to_the_tasks(local_ray):
    """Ray keeps a CPU for the life of an actor that names any resource (num_gpus=0 included),
    which left the renders one core of two while the model waited for them; by default the
    actors hold none: the tasks run on every CPU beside them."""
    from anchordream_ray.executor import RayExecutor

    executor = RayExecutor(actors=2)
    with executor.stream_with_state(os.getpid, lambda pid, x: pid, [0, 1, 2, 3]) as jobs:
        assert len({pid for _, pid in jobs}) == 2           # both actors are up and ran jobs
        assert local_ray.available_resources().get("CPU") == 2
        assert executor.map(lambda x: -x, [1, 2, 3]) == [-1, -2, -3]
    held = RayExecutor(actors=1, num_cpus_per_actor=1)
    with held.stream_with_state(os.getpid, lambda pid, x: pid, [0, 1]) as jobs:
        assert len(list(jobs)) == 2 and local_ray.available_resources().get("CPU") == 1


def slow_job(folder: str, item: int) -> int:
    """Marks its start (item, worker pid), sleeps, then writes its output atomically."""
    folder = Path(folder)
    (folder / f"start-{item}-{os.getpid()}").touch()
    time.sleep(3 if item == 1 else 0.2)
    atomic.write_text(folder / f"out-{item}.txt", str(item))
    return item * 10


def kill_the_actor_in_job_1(executor, ray, folder: Path, jobs: int, restart: bool, **options) -> tuple[dict, int]:
    """``map_with_state`` of ``jobs`` slow jobs in a thread, the one actor killed (Ray then
    restarts it, or not) while it runs job 1; what the call returned or raised, and the pid
    that ran job 1 first."""
    outcome: dict[str, object] = {}

    def run() -> None:
        try:
            outcome["results"] = executor.map_with_state(functools.partial(str, str(folder)), slow_job, range(jobs),
                                                         **options)
        except BaseException as exc:  # noqa: BLE001 - the caller checks it
            outcome["error"] = exc

    thread = threading.Thread(target=run)
    thread.start()
    deadline = time.monotonic() + 120
    while not list(folder.glob("start-1-*")) and time.monotonic() < deadline:
        time.sleep(0.05)
    (first_pid,) = [int(p.name.rsplit("-", 1)[1]) for p in folder.glob("start-1-*")]
    (name,) = [a["name"] for a in ray.util.list_named_actors(all_namespaces=True)
               if a["name"].startswith(f"anchordream-{executor.run_id}-")]
    ray.kill(ray.get_actor(name), no_restart=not restart)   # restart: as a node or OOM kill would
    thread.join(timeout=180)
    assert not thread.is_alive()
    return outcome, first_pid


def test_an_actor_killed_in_the_middle_of_a_job_loses_and_duplicates_nothing(executor, local_ray, tmp_path):
    done: list[int] = []
    outcome, first_pid = kill_the_actor_in_job_1(executor, local_ray, tmp_path, 4, restart=True,
                                                 on_result=lambda i, r: done.append(i))
    assert "error" not in outcome, outcome.get("error")
    assert outcome["results"] == [0, 10, 20, 30]
    assert sorted(done) == [0, 1, 2, 3]               # each result recorded once
    starts = sorted(p.name for p in tmp_path.glob("start-1-*"))
    assert len(starts) == 2 and f"start-1-{first_pid}" in starts   # item 1 ran again, on the restarted actor
    assert sorted(p.name for p in tmp_path.glob("out-*")) == [f"out-{i}.txt" for i in range(4)]
    assert not [p for p in tmp_path.iterdir() if atomic.STALE.match(p.name)]


def test_an_actor_that_cannot_come_back_is_one_line_saying_what_to_do(executor, local_ray, tmp_path):
    outcome, _ = kill_the_actor_in_job_1(executor, local_ray, tmp_path, 3, restart=False, description="generating")
    error = outcome.get("error")
    assert isinstance(error, AnchorDreamError), outcome
    assert "\n" not in str(error) and str(error).startswith("generating: a Ray worker died") and "run again" in str(error)
