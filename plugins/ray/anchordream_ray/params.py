"""The ``execution.params`` of ``executor: ray`` (light: no ray import)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator


class RayParams(BaseModel):
    model_config = ConfigDict(extra="forbid")

    address: str | None = Field(None, description=(
        "the Ray cluster to join: 'auto' (the one `ray start` runs on this machine) or HOST:PORT; "
        "omitted: a Ray of its own on this machine"))
    num_cpus: int | None = Field(None, ge=1, description=(
        "CPUs of the Ray started on this machine (no address); a cluster's are set by `ray start --num-cpus`"))
    num_gpus: int | None = Field(None, ge=0, description=(
        "GPUs of the Ray started on this machine (no address); Ray's count if omitted"))
    workers: int | None = Field(None, ge=1, description=(
        "at most this many CPU jobs at once (execution.workers); the cluster's CPUs if omitted"))
    actors: int | None = Field(None, ge=1, description=(
        "generate stage: actors, each holding one model; GPUs / num_gpus_per_actor if omitted (1 without GPUs)"))
    num_gpus_per_actor: float | None = Field(None, ge=0, description=(
        "GPUs each model-holding actor reserves; 1 if the cluster has GPUs, else 0 (the CPU)"))
    num_cpus_per_actor: float = Field(0, ge=0, description=(
        "CPUs each model-holding actor holds while it lives (Ray sets its OMP_NUM_THREADS to this, at least 1); 0: "
        "none, the render tasks keep every core (its model works on the GPU, or on the CPU between renders)"))
    max_retries: int = Field(3, ge=0, description=(
        "times a job whose worker died is run again, and times an actor is restarted"))

    @model_validator(mode="after")
    def _local_only(self) -> RayParams:
        if self.address is not None:
            given = [name for name in ("num_cpus", "num_gpus") if getattr(self, name) is not None]
            if given:
                raise ValueError(f"{' and '.join(given)} size a Ray started on this machine; with an address "
                                 "each machine's `ray start --num-cpus/--num-gpus` sets them: leave them out")
        return self
