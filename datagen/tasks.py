"""One function for "run these independent tasks and keep each result as it lands", used by
``f2f fly`` over many forests (:mod:`datagen.forest_fly`) and by ``f2f bench paper2``'s
trajectory re-flights and Fig. 8 flights (:mod:`bench.paper2.compute`).

A task is a picklable callable applied to one job; its result (never a file: a Ray node
shares no disk with this process) comes back here, and ``on_result`` writes it in this
process as it finishes, so a run killed half way keeps what finished. Three places run it:
this process (one worker), a spawned process pool that exits with this process, or one Ray
task per job (:func:`datagen.ray_backend.connect`). The results are the same on all three.
Datasets do not come through here: they have their own shards and resume
(:mod:`datagen.pool`, :mod:`datagen.ray_backend`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from datagen.errors import DatasetError
from f2f.errors import F2FError


def pool_map(fn: Callable[[Any], Any], jobs: list[Any], *, workers: int = 1,
             backend: str = "local", ray_address: str | None = None, progress: bool = False,
             desc: str = "", unit: str = "it",
             on_result: Callable[[Any, Any], None] | None = None) -> list[Any]:
    """``[fn(j) for j in jobs]`` with a progress bar: in this process with one local worker,
    else in a spawned pool of ``workers`` that exits with this process, or one Ray task per
    job (``backend="ray"``). ``on_result(job, result)`` runs in this process as each job
    finishes; the results come back in the order of ``jobs``. A task's own one-line
    :class:`f2f.errors.F2FError` reaches the caller as itself on either backend."""
    from tqdm import tqdm

    if not jobs:
        return []
    out: list[Any] = [None] * len(jobs)
    with tqdm(total=len(jobs), desc=desc, unit=unit, disable=not progress,
              leave=False) as bar:
        def done(i: int, res: Any) -> None:
            out[i] = res
            if on_result is not None:
                on_result(jobs[i], res)
            bar.update(1)

        if backend == "ray":
            _ray_map(fn, jobs, ray_address, desc, done)
        elif workers <= 1:
            for i, j in enumerate(jobs):
                done(i, fn(j))
        else:
            _local_map(fn, jobs, workers, done)
    return out


def _local_map(fn: Callable[[Any], Any], jobs: list[Any], workers: int,
               done: Callable[[int, Any], None]) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from f2f.workers import exit_with_parent

    ctx = multiprocessing.get_context("spawn")  # never fork a process holding GL state
    with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=ctx,
                             initializer=exit_with_parent, initargs=(os.getpid(),)) as ex:
        futures = {ex.submit(fn, j): i for i, j in enumerate(jobs)}
        for fut in as_completed(futures):
            done(futures[fut], fut.result())


def _ray_map(fn: Callable[[Any], Any], jobs: list[Any], ray_address: str | None, desc: str,
             done: Callable[[int, Any], None]) -> None:
    from datagen.ray_backend import connect

    ray = connect(ray_address)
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
