"""The Ray executor: ``stream`` / ``map`` run CPU tasks (expand, render), ``stream_with_state``
/ ``map_with_state`` a pool of actors that each build their state once (the generate stage's
backbone, on ``num_gpus_per_actor`` GPUs), as soon as they are started: while the driver
waits for renders, the models load.

Exactly once: a job is a pure function of its item that writes its outputs atomically under
a name its item decides (``renders/<id>.mp4``, ``generated/<id>.mp4``), and the driver
records what is done. A task whose worker died is run again (``max_retries``), an actor that
died is restarted and its jobs run again (``max_restarts`` / ``max_task_retries``): a job run
twice writes the same files again, and a job that was lost is redone on the next run, which
reads the record. Each item's result comes back once, into its place.

Without ``address`` the executor starts Ray on this machine (``ray.init()``), once per process;
with ``address: auto`` it joins the cluster that ``ray start`` runs. Tasks and actors are
not detached: they end with the driver.
"""

from __future__ import annotations

import os
import uuid
from collections import deque
from collections.abc import Callable, Generator, Iterable, Sized
from typing import Any

import ray
from ray.exceptions import RayError, RayTaskError

from anchordream.errors import AnchorDreamError
from anchordream.executors import JobStream, collect, size_of

from .params import RayParams

#: what the workers of a cluster need from the driver's environment (headless GL, progress switch)
_PASSED_ON = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "ANCHORDREAM_PROGRESS")


def connect(params: RayParams) -> None:
    """Join Ray once per process: the running connection, else ``params.address``, else a
    Ray of its own on this machine. A missing cluster is one line saying what to do."""
    if ray.is_initialized():
        return
    options: dict[str, Any] = {"include_dashboard": False, "logging_level": "WARNING"}
    if params.address is None:   # its workers inherit this process's environment
        options.update(num_cpus=params.num_cpus, num_gpus=params.num_gpus)
        allow_slow_start()
    else:   # a cluster's workers were started by `ray start`: they get it as a runtime env
        env = {k: os.environ[k] for k in _PASSED_ON if k in os.environ}
        options["runtime_env"] = {"env_vars": env} if env else None
    try:
        _init(params.address, options)
    except (ConnectionError, TimeoutError, RuntimeError) as exc:
        if params.address is None:
            raise AnchorDreamError(f"cannot start Ray on this machine ({type(exc).__name__}: "
                                   f"{str(exc).splitlines()[0] if str(exc) else ''}); see `ray status`") from None
        raise AnchorDreamError(
            f"execution.params.address: no Ray cluster at {params.address!r}; start one with `ray start --head` "
            "(and `ray start --address=HEAD:6379` on each other machine), or leave address out to run Ray "
            "on this machine only") from None


def _init(address: str | None, options: dict[str, Any]) -> None:
    """``ray.init``, once more if the Ray it started here gave up waiting for its raylet (a fixed
    30 s, which a loaded machine can take), then as a one-line error."""
    for attempt in (1, 2):
        try:
            ray.init(address=address, **options)
            return
        except Exception as exc:  # noqa: BLE001 - Ray raises a bare Exception for this one
            if address is not None or "timed out during startup" not in str(exc):
                raise
            ray.shutdown()
            if attempt == 2:
                raise RuntimeError(str(exc)) from None


def allow_slow_start() -> None:
    """On a loaded machine Ray's agent may need more than the raylet's 30 s to start (the
    raylet then aborts, and ``ray.init`` with it): give it 3 minutes unless told otherwise."""
    os.environ.setdefault("RAY_agent_register_timeout_ms", "180000")


def _unwrap(exc: RayTaskError) -> BaseException:
    """The job's own exception (an AnchorDreamError stays one line), not Ray's wrapper."""
    cause = getattr(exc, "cause", None)
    return cause if isinstance(cause, BaseException) else exc


class _Worker:
    """A Ray actor holding ``factory()``, built as soon as it starts (and again when Ray
    restarts it); a failure to build it is the error of its first job."""

    def __init__(self, factory: Callable[[], Any]):
        self.factory = factory
        self.state: list[Any] = []
        self.error: Exception | None = None
        try:
            self.state.append(factory())
        except Exception as exc:  # noqa: BLE001 - raised by the first job, as that job's error
            self.error = exc

    def run(self, fn: Callable[[Any, Any], Any], item: Any) -> Any:
        if self.error is not None:
            raise self.error
        return fn(self.state[0], item)

    def pid(self) -> int:
        return os.getpid()


class RayExecutor:
    """Runs jobs as Ray tasks, and stateful jobs on a pool of Ray actors."""

    Params = RayParams

    def __init__(self, **params: Any):
        self.params = RayParams(**params)
        connect(self.params)
        resources = ray.cluster_resources()
        self.cpus = int(resources.get("CPU", 1)) or 1
        self.gpus = float(resources.get("GPU", 0))
        #: jobs at once (the render stage shares a machine's cores out by it)
        self.workers = min(self.params.workers or self.cpus, self.cpus)
        self.run_id = uuid.uuid4().hex[:8]
        self._actors_started = 0
        #: task streams not yet ended: actors started meanwhile leave them a CPU
        self._task_streams = 0
        #: per factory (its id), the factory and the actors prepare() started for its stream to come
        self._prepared: dict[int, tuple[Any, list[Any]]] = {}

    # -- stateless jobs: tasks -------------------------------------------------------------
    def stream(self, fn: Callable[[Any], Any], items: Iterable[Any], description: str = "jobs",
               total: int | None = None) -> JobStream:
        """``fn(item)`` per item as Ray tasks of 1 CPU; ``params.workers`` of them at most at
        once if set, else a list of items is submitted whole (Ray queues them by the CPUs, so
        they never wait for the driver) and a lazy one two per CPU ahead."""
        task = ray.remote(fn).options(num_cpus=1, max_retries=self.params.max_retries, retry_exceptions=False,
                                      name=f"anchordream-{description}")
        count = size_of(items, total)
        slots = [None] * (self.params.workers or (count if isinstance(items, Sized) else 2 * self.cpus) or 1)
        return JobStream(self._counted(self._jobs(lambda _, item: task.remote(item), slots, items, description)))

    def _counted(self, jobs: Generator) -> Generator:
        self._task_streams += 1
        try:
            yield from jobs
        finally:
            self._task_streams -= 1

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any], description: str = "jobs") -> list:
        items = list(items)
        return collect(self.stream(fn, items, description), len(items), description)

    # -- stateful jobs: a pool of actors ---------------------------------------------------
    def actor_resources(self, jobs: int | None) -> tuple[int, float]:
        """(actors, GPUs per actor) for ``jobs`` jobs (None: not known), checked against the cluster."""
        p = self.params
        gpus = p.num_gpus_per_actor if p.num_gpus_per_actor is not None else (1.0 if self.gpus >= 1 else 0.0)
        if gpus > self.gpus:
            raise AnchorDreamError(
                f"execution.params.num_gpus_per_actor: {gpus:g} but the Ray cluster has {self.gpus:g} GPU(s); "
                "set num_gpus_per_actor: 0 to run the model on CPUs, or join a cluster with GPUs")
        fit_gpu = int(self.gpus // gpus) if gpus else None
        fit_cpu = int(self.cpus // p.num_cpus_per_actor) if p.num_cpus_per_actor else None
        actors = p.actors or (fit_gpu if fit_gpu is not None else 1)
        if fit_gpu is not None and actors > fit_gpu:
            raise AnchorDreamError(
                f"execution.params.actors: {actors} actors of {gpus:g} GPU(s) need {actors * gpus:g} GPUs; the Ray "
                f"cluster has {self.gpus:g}: set actors: {fit_gpu} or fewer, or num_gpus_per_actor lower")
        if fit_cpu is not None and actors > fit_cpu:
            raise AnchorDreamError(
                f"execution.params.actors: {actors} actors of {p.num_cpus_per_actor:g} CPU(s) need "
                f"{actors * p.num_cpus_per_actor:g} CPUs; the Ray cluster has {self.cpus}: set actors: "
                f"{max(fit_cpu, 1)} or fewer, or num_cpus_per_actor lower")
        return max(1, min(actors, jobs if jobs is not None else actors)), gpus

    def start_actors(self, factory: Callable[[], Any], count: int, gpus: float) -> list[Any]:
        """``count`` actors, each building ``factory()`` as soon as Ray places it."""
        p = self.params
        cls = ray.remote(_Worker)
        first, self._actors_started = self._actors_started, self._actors_started + count
        # num_cpus always given: Ray keeps one CPU for the life of an actor that names any other resource
        return [cls.options(num_cpus=p.num_cpus_per_actor, num_gpus=gpus, max_restarts=p.max_retries,
                            max_task_retries=p.max_retries, max_concurrency=1,
                            name=f"anchordream-{self.run_id}-{i}").remote(factory) for i in range(first, first + count)]

    def _fit_beside_tasks(self, actors: int, tasks: bool) -> int:
        """How many of ``actors`` can start now and leave the tasks (running or to come, if
        ``tasks``) a CPU: all of them unless they hold CPUs (``num_cpus_per_actor``)."""
        held = self.params.num_cpus_per_actor
        if not held or not tasks:
            return actors
        return min(actors, int((self.cpus - 1) // held))

    def stream_with_state(self, factory: Callable[[], Any], fn: Callable[[Any, Any], Any], items: Iterable[Any],
                          description: str = "jobs", total: int | None = None) -> JobStream:
        """``fn(state, item)`` per item on a pool of actors, each building ``factory()`` once,
        from the moment the stream is made. Each actor has one job running and one waiting,
        so it does not wait for the driver; the actors end with the stream.

        Actors hold no CPU unless ``num_cpus_per_actor`` says so; those that do
        leave a running task stream of this executor (the renders this stream's items come
        from) a CPU: those that would take the last one start when the tasks end, or when
        this stream's items do."""
        count = size_of(items, total)
        if count == 0:
            return JobStream(_nothing())
        actors, gpus = self.actor_resources(count)
        ready = self._prepared.pop(id(factory), (None, []))[1]
        for extra in ready[actors:]:
            ray.kill(extra, no_restart=True)
        ready = ready[:actors]
        now = max(self._fit_beside_tasks(actors, self._task_streams > 0) - len(ready), 0)
        return JobStream(self._on_actors(factory, fn, items, description, ready, now, actors - len(ready) - now, gpus))

    def prepare(self, factory: Callable[[], Any]) -> Callable[[], None]:
        """Start the actors of a ``stream_with_state(factory, ...)`` to come (the same
        ``factory`` object), now, so that they build their state while the caller does other
        work (the pipeline calls it before it expands: the models load during the expansion);
        actors that hold CPUs leave the tasks one. Returns what ends those that no stream took."""
        if id(factory) not in self._prepared:
            actors, gpus = self.actor_resources(None)
            now = self._fit_beside_tasks(actors, tasks=True)
            self._prepared[id(factory)] = (factory, self.start_actors(factory, now, gpus) if now > 0 else [])

        def end() -> None:
            for actor in self._prepared.pop(id(factory), (None, []))[1]:
                ray.kill(actor, no_restart=True)
        return end

    def _on_actors(self, factory: Callable[[], Any], fn: Callable[[Any, Any], Any], items: Iterable[Any],
                   description: str, ready: list[Any], now: int, later: int,
                   gpus: float) -> Generator[tuple[int, Any] | None, None, None]:
        actors = [*ready, *self.start_actors(factory, now, gpus)]

        def more(input_done: bool) -> list[Any]:
            nonlocal later
            if not later or (self._task_streams and not input_done):
                return []
            started = self.start_actors(factory, later, gpus)
            actors.extend(started)
            later = 0
            return [*started, *started]

        try:
            fn_ref = ray.put(fn)
            yield from self._jobs(lambda actor, item: actor.run.remote(fn_ref, item), [*actors, *actors],
                                  items, description, more)
        finally:
            for actor in actors:
                ray.kill(actor, no_restart=True)

    def map_with_state(self, factory: Callable[[], Any], fn: Callable[[Any, Any], Any], items: Iterable[Any],
                       description: str = "jobs", on_result: Callable[[int, Any], None] | None = None) -> list:
        items = list(items)
        return collect(self.stream_with_state(factory, fn, items, description), len(items), description, on_result)

    # -- shared ----------------------------------------------------------------------------
    def _jobs(self, submit: Callable[[Any, Any], Any], slots: list[Any], items: Iterable[Any], description: str,
              more: Callable[[bool], list[Any]] | None = None) -> Generator[tuple[int, Any] | None, None, None]:
        """The one loop: ``submit(slot, item)`` into each free slot (an actor, or a task's
        place), the first ones when started if ``items`` is a list (a lazy iterable is read on
        the first ``next``), then one more as each job finishes, before its result is handed
        on; each result once. ``more(input_done)``: slots opened since (actors started late);
        while there is none, the input is read ahead (which drives the tasks it comes from)."""
        source = enumerate(items)
        ahead: deque[tuple[int, Any]] = deque()
        free = list(slots)
        owner: dict[Any, tuple[int, Any]] = {}
        input_done = False

        def take() -> tuple[int, Any] | None:
            nonlocal input_done
            if ahead or input_done:
                return ahead.popleft() if ahead else None
            nxt = next(source, None)
            input_done = nxt is None
            return nxt

        def fill() -> None:
            if more is not None:
                free.extend(more(input_done))
            while free:
                nxt = take()
                if nxt is None:
                    return
                slot = free.pop(0)
                owner[submit(slot, nxt[1])] = (nxt[0], slot)

        try:
            if isinstance(items, Sized):
                fill()
            yield None
            fill()
            while owner or ahead or not input_done:
                if not owner:   # no slot open yet (the actors wait for the tasks): read ahead
                    if not input_done:
                        nxt = next(source, None)
                        input_done = nxt is None
                        if nxt is not None:
                            ahead.append(nxt)
                    fill()
                    continue
                (done,), _ = ray.wait(list(owner), num_returns=1)
                i, slot = owner.pop(done)
                free.append(slot)
                try:
                    result = ray.get(done)
                except RayTaskError as exc:
                    raise _unwrap(exc) from None
                except RayError as exc:   # the worker died more often than max_retries allows
                    raise AnchorDreamError(
                        f"{description}: a Ray worker died and its job was retried "
                        f"{self.params.max_retries} time(s) ({type(exc).__name__}); what was done is kept: run "
                        "again to go on, or raise execution.params.max_retries") from None
                fill()
                yield i, result
        except BaseException:
            for ref in owner:
                try:
                    ray.cancel(ref, force=True)
                except (ValueError, TypeError):  # an actor's job: the actors are killed instead
                    pass
            raise


def _nothing() -> Generator[None, None, None]:
    yield None
