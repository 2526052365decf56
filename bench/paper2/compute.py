"""Where the benchmark's simulation runs: this machine's processes or a Ray cluster.

``--backend local`` (the default) runs ``--workers`` spawned processes here. ``--backend ray``
sends the same work to a Ray cluster (``--ray-address``, or ``RAY_ADDRESS``; without either a
local Ray instance is started): the datasets through :func:`datagen.jobs.run_job`'s Ray
backend (rows come back to this process, which writes every file), the trajectory
re-flights and Fig. 8's flights as one Ray task each (:func:`pool_map`; their results, not
files, come back). Every file a task needs travels with it by value
(:class:`f2f.shipped.ShippedFile`), so the nodes need f2f installed at this checkout's
versions, ``MUJOCO_GL`` set, and no shared file system. The bytes of every result are the
same on either backend and any worker count. Model training stays in this process.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from datagen.errors import DatasetError
from datagen.jobs import Backend
from f2f.errors import F2FError, InvalidParameterError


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
    """``[fn(j) for j in jobs]`` with a progress bar: in this process with one local worker,
    else in a spawned pool of ``compute.workers`` that exits with this process, or one Ray
    task per job. ``on_result(job, result)`` runs in this process as each job finishes (so a
    killed run keeps what finished); the results come back in the order of ``jobs``."""
    from tqdm import tqdm

    if not jobs:
        return []
    out: list[Any] = [None] * len(jobs)
    with tqdm(total=len(jobs), desc=desc, disable=not progress) as bar:
        def done(i: int, res: Any) -> None:
            out[i] = res
            if on_result is not None:
                on_result(jobs[i], res)
            bar.update(1)

        if compute.backend == "ray":
            _ray_map(fn, jobs, compute, desc, done)
        elif compute.workers <= 1:
            for i, j in enumerate(jobs):
                done(i, fn(j))
        else:
            _local_map(fn, jobs, compute.workers, done)
    return out


def _local_map(fn: Callable[[Any], Any], jobs: list[Any], workers: int,
               done: Callable[[int, Any], None]) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from f2f.workers import exit_with_parent

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=ctx,
                             initializer=exit_with_parent, initargs=(os.getpid(),)) as ex:
        futures = {ex.submit(fn, j): i for i, j in enumerate(jobs)}
        for fut in as_completed(futures):
            done(futures[fut], fut.result())


def _ray_map(fn: Callable[[Any], Any], jobs: list[Any], compute: Compute, desc: str,
             done: Callable[[int, Any], None]) -> None:
    from datagen.ray_backend import connect

    ray = connect(compute.ray_address)
    remote = ray.remote(fn)
    refs = {remote.remote(j): i for i, j in enumerate(jobs)}
    pending = list(refs)
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        i = refs[ready[0]]
        try:
            res = ray.get(ready[0])
        except ray.exceptions.RayError as e:
            for r in pending:
                ray.cancel(r)
            cause = getattr(e, "cause", None)
            if isinstance(cause, F2FError):  # the task's own one-line error, as locally
                raise cause from None
            raise DatasetError(f"a Ray task failed ({desc}, item {i}): {e}; what finished is "
                               "kept, rerun the same command to resume") from e
        done(i, res)
