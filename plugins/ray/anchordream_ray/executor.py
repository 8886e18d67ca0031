"""The Ray executor: ``map`` runs CPU tasks (expand, render), ``map_with_state`` a pool of
actors that each build their state once (the generate stage's backbone, on ``num_gpus_per_actor``
GPUs).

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
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import ray
from ray.exceptions import RayError, RayTaskError

from anchordream.errors import AnchorDreamError
from anchordream.progress import progress_bar

from .params import RayParams

#: what the workers need from the driver's environment (headless GL, progress switch)
_PASSED_ON = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "ANCHORDREAM_PROGRESS")


def connect(params: RayParams) -> None:
    """Join Ray once per process: the running connection, else ``params.address``, else a
    Ray of its own on this machine. A missing cluster is one line saying what to do."""
    if ray.is_initialized():
        return
    env = {k: os.environ[k] for k in _PASSED_ON if k in os.environ}
    options: dict[str, Any] = {"include_dashboard": False, "logging_level": "WARNING",
                               "runtime_env": {"env_vars": env} if env else None}
    if params.address is None:
        options.update(num_cpus=params.num_cpus, num_gpus=params.num_gpus)
        allow_slow_start()
    try:
        ray.init(address=params.address, **options)
    except (ConnectionError, TimeoutError, RuntimeError) as exc:
        if params.address is None:
            raise AnchorDreamError(f"cannot start Ray on this machine ({type(exc).__name__}: "
                                   f"{str(exc).splitlines()[0] if str(exc) else ''}); see `ray status`") from None
        raise AnchorDreamError(
            f"execution.params.address: no Ray cluster at {params.address!r}; start one with `ray start --head` "
            "(and `ray start --address=HEAD:6379` on each other machine), or leave address out to run Ray "
            "on this machine only") from None


def allow_slow_start() -> None:
    """On a loaded machine Ray's agent may need more than the raylet's 30 s to start (the
    raylet then aborts, and ``ray.init`` with it): give it 3 minutes unless told otherwise."""
    os.environ.setdefault("RAY_agent_register_timeout_ms", "180000")


def _unwrap(exc: RayTaskError) -> BaseException:
    """The job's own exception (an AnchorDreamError stays one line), not Ray's wrapper."""
    cause = getattr(exc, "cause", None)
    return cause if isinstance(cause, BaseException) else exc


class _Worker:
    """A Ray actor holding ``factory()``, built on its first job (so that a failure is that
    job's error) and again when Ray restarts the actor."""

    def __init__(self, factory: Callable[[], Any]):
        self.factory = factory
        self.state: list[Any] = []

    def run(self, fn: Callable[[Any, Any], Any], item: Any) -> Any:
        if not self.state:
            self.state.append(self.factory())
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

    # -- stateless jobs: tasks -------------------------------------------------------------
    def map(self, fn: Callable[[Any], Any], items: Sequence[Any], description: str = "jobs") -> list:
        items = list(items)
        if not items:
            return []
        task = ray.remote(fn).options(num_cpus=1, max_retries=self.params.max_retries, retry_exceptions=False,
                                      name=f"anchordream-{description}")
        refs: dict[Any, int] = {}
        queue = iter(enumerate(items))

        def submit() -> bool:
            nxt = next(queue, None)
            if nxt is not None:
                refs[task.remote(nxt[1])] = nxt[0]
            return nxt is not None

        while len(refs) < self.workers and submit():
            pass
        return self._collect(refs, len(items), description, refill=lambda ref: submit())

    # -- stateful jobs: a pool of actors ---------------------------------------------------
    def actor_resources(self, jobs: int) -> tuple[int, float]:
        """(actors, GPUs per actor) for ``jobs`` jobs, checked against the cluster."""
        p = self.params
        gpus = p.num_gpus_per_actor if p.num_gpus_per_actor is not None else (1.0 if self.gpus >= 1 else 0.0)
        if gpus > self.gpus:
            raise AnchorDreamError(
                f"execution.params.num_gpus_per_actor: {gpus:g} but the Ray cluster has {self.gpus:g} GPU(s); "
                "set num_gpus_per_actor: 0 to run the model on CPUs, or join a cluster with GPUs")
        fit_gpu = int(self.gpus // gpus) if gpus else None
        fit_cpu = int(self.cpus // p.num_cpus_per_actor)
        actors = p.actors or (fit_gpu if fit_gpu is not None else 1)
        if fit_gpu is not None and actors > fit_gpu:
            raise AnchorDreamError(
                f"execution.params.actors: {actors} actors of {gpus:g} GPU(s) need {actors * gpus:g} GPUs; the Ray "
                f"cluster has {self.gpus:g}: set actors: {fit_gpu} or fewer, or num_gpus_per_actor lower")
        if actors > fit_cpu:
            raise AnchorDreamError(
                f"execution.params.actors: {actors} actors of {p.num_cpus_per_actor:g} CPU(s) need "
                f"{actors * p.num_cpus_per_actor:g} CPUs; the Ray cluster has {self.cpus}: set actors: "
                f"{max(fit_cpu, 1)} or fewer, or num_cpus_per_actor lower")
        return max(1, min(actors, jobs)), gpus

    def start_actors(self, factory: Callable[[], Any], count: int, gpus: float) -> list[Any]:
        p = self.params
        cls = ray.remote(_Worker)
        return [cls.options(num_cpus=p.num_cpus_per_actor, num_gpus=gpus, max_restarts=p.max_retries,
                            max_task_retries=p.max_retries, max_concurrency=1,
                            name=f"anchordream-{self.run_id}-{i}").remote(factory) for i in range(count)]

    def map_with_state(self, factory: Callable[[], Any], fn: Callable[[Any, Any], Any], items: Iterable[Any],
                       description: str = "jobs", on_result: Callable[[int, Any], None] | None = None) -> list:
        """``fn(state, item)`` per item on a pool of actors, each building ``factory()`` once;
        ``on_result(i, result)`` here as each finishes. Each actor has one job running and one
        waiting, so it never waits for the driver."""
        items = list(items)
        if not items:
            return []
        count, gpus = self.actor_resources(len(items))
        actors = self.start_actors(factory, count, gpus)
        fn_ref = ray.put(fn)
        owner: dict[Any, tuple[int, Any]] = {}
        queue = iter(enumerate(items))

        def submit(actor: Any) -> None:
            nxt = next(queue, None)
            if nxt is not None:
                owner[actor.run.remote(fn_ref, nxt[1])] = (nxt[0], actor)

        for actor in actors:
            submit(actor)
            submit(actor)
        refs = {ref: i for ref, (i, _) in owner.items()}

        def refill(done: Any) -> None:
            before = set(owner)
            submit(owner.pop(done)[1])
            refs.update({ref: owner[ref][0] for ref in set(owner) - before})

        try:
            return self._collect(refs, len(items), description, refill=refill, on_result=on_result)
        finally:
            for actor in actors:
                ray.kill(actor, no_restart=True)

    # -- shared ----------------------------------------------------------------------------
    def _collect(self, refs: dict[Any, int], total: int, description: str, refill: Callable[[Any], Any],
                 on_result: Callable[[int, Any], None] | None = None) -> list:
        results: list[Any] = [None] * total
        try:
            with progress_bar(description, total=total) as advance:
                while refs:
                    (done,), _ = ray.wait(list(refs), num_returns=1)
                    i = refs.pop(done)
                    try:
                        results[i] = ray.get(done)
                    except RayTaskError as exc:
                        raise _unwrap(exc) from None
                    except RayError as exc:   # the worker died more often than max_retries allows
                        raise AnchorDreamError(
                            f"{description}: a Ray worker died and its job was retried "
                            f"{self.params.max_retries} time(s) ({type(exc).__name__}); what was done is kept: run "
                            "again to go on, or raise execution.params.max_retries") from None
                    refill(done)
                    if on_result is not None:
                        on_result(i, results[i])
                    advance()
        except BaseException:
            for ref in refs:
                try:
                    ray.cancel(ref, force=True)
                except (ValueError, TypeError):  # an actor's job: the actors are killed instead
                    pass
            raise
        return results
