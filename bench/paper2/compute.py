"""Where the benchmark's simulation runs: this machine's processes or a Ray cluster.

``--backend local`` (the default) runs ``--workers`` spawned processes here. ``--backend ray``
sends the same work to a Ray cluster (``--ray-address``, or ``RAY_ADDRESS``; without either a
local Ray instance is started): the datasets through :func:`datagen.jobs.run_job`'s Ray
backend (rows come back to this process, which writes every file), the trajectory
re-flights and Fig. 8's flights as one Ray task each (:func:`datagen.tasks.pool_map`; their
results, not files, come back). Every file a task needs travels with it by value
(:class:`f2f.shipped.ShippedFile`), so the nodes need f2f installed at this checkout's
versions, ``MUJOCO_GL`` set, and no shared file system. The bytes of every result are the
same on either backend and any worker count. Model training stays in this process.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from datagen import tasks
from datagen.jobs import Backend
from f2f.errors import InvalidParameterError


@dataclass(frozen=True)
class Compute:
    workers: int = 1  # processes on this machine (local backend)
    backend: Backend = "local"  # "local" or "ray"
    ray_address: str | None = None  # Ray cluster (None: RAY_ADDRESS, else a local instance)

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise InvalidParameterError(f"--workers must be >= 1, got {self.workers}")
        if self.backend not in ("local", "ray"):
            raise InvalidParameterError(f"unknown --backend {self.backend!r}; use 'local' or "
                                        "'ray'")
        if self.ray_address is not None and self.backend != "ray":
            raise InvalidParameterError("--ray-address needs --backend ray")

    def job_kwargs(self) -> dict[str, Any]:
        """:func:`datagen.jobs.run_job`'s options for this compute."""
        return {"workers": self.workers, "backend": self.backend,
                "ray_address": self.ray_address}

    def describe(self) -> str:
        if self.backend == "local":
            return f"{self.workers} worker{'s' if self.workers != 1 else ''}"
        return f"Ray ({self.ray_address or os.environ.get('RAY_ADDRESS') or 'local instance'})"


def pool_map(fn: Callable[[Any], Any], jobs: list[Any], compute: Compute, progress: bool,
             desc: str, on_result: Callable[[Any, Any], None] | None = None) -> list[Any]:
    """:func:`datagen.tasks.pool_map` on ``compute``'s backend and workers."""
    return tasks.pool_map(fn, jobs, workers=compute.workers, backend=compute.backend,
                          ray_address=compute.ray_address, progress=progress, desc=desc,
                          on_result=on_result)
