"""The local backend: a pool of spawned worker processes, each with one simulator, each
writing its units' rows into their shards (in this process when ``workers == 1``)."""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import queue as queue_mod
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from tqdm import tqdm

from datagen import schema
from datagen.errors import DatasetError
from datagen.provenance import shard_attrs
from datagen.sample import JobSpec, maker_for
from datagen.units import Unit, spec_columns
from datagen.writer import ShardWriter

_W_SPEC: JobSpec | None = None
_W_QUEUE: Any = None
_W_PARENT: int = 0


def write_unit(spec: JobSpec, unit: Unit, key_json: str, on_row: Any = None) -> int:
    """Produce ``unit``'s samples into its shard, committing each row; return rows written."""
    maker = maker_for(spec)
    cols = spec_columns(spec)
    with ShardWriter(unit.path, cols, spec.compression, key_json, shard_attrs(spec)) as w:
        for i in unit.indices:
            if _W_PARENT and os.getppid() != _W_PARENT:
                os._exit(3)  # the job was killed: stop before writing into a stale shard
            t0 = time.perf_counter()
            row = maker.make(i)
            schema.check_row(row, cols)
            w.append(row, compute_s=time.perf_counter() - t0)
            if on_row is not None:
                on_row(i)
    return len(unit.indices)


def _init_worker(spec: JobSpec, q: Any, parent: int) -> None:
    global _W_SPEC, _W_QUEUE, _W_PARENT
    _W_SPEC, _W_QUEUE, _W_PARENT = spec, q, parent
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("OpenGL").setLevel(logging.WARNING)
    maker_for(spec)  # build the simulator before the first unit arrives


def _worker_unit(unit: Unit, key_json: str) -> int:
    assert _W_SPEC is not None
    return write_unit(_W_SPEC, unit, key_json, on_row=_W_QUEUE.put)


def run_local(spec: JobSpec, units: list[Unit], key_json: str, workers: int, bar: tqdm) -> None:
    """Produce ``units`` with ``workers`` processes (in this process when ``workers == 1``).

    A worker that dies (segfault, OOM kill) breaks the pool: the job stops with an error
    instead of waiting forever, and a rerun resumes from the committed rows.
    """
    if not units:  # every sample is saved already: nothing to produce
        return
    if workers <= 1 or len(units) == 1 and len(units[0].indices) == 1:
        for u in units:
            write_unit(spec, u, key_json, on_row=lambda _i: bar.update(1))
        return
    ctx = mp.get_context("spawn")  # never fork a process holding h5py/GL state
    q = ctx.Queue()
    workers = min(workers, len(units))
    pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                               initargs=(spec, q, os.getpid()))
    try:
        futures = [pool.submit(_worker_unit, u, key_json) for u in units]
        while True:
            try:
                q.get(timeout=0.25)
                bar.update(1)
                continue
            except queue_mod.Empty:
                pass
            for fut in futures:
                if fut.done() and fut.exception() is not None:
                    fut.result()  # re-raise the worker's error here
            if all(fut.done() for fut in futures):
                break
        while True:  # the last progress ticks
            try:
                q.get_nowait()
                bar.update(1)
            except queue_mod.Empty:
                break
    except BrokenProcessPool as e:
        _stop(pool)
        raise DatasetError(
            f"a worker process died ({e}); the committed samples are kept, rerun the same "
            "command to resume (try --workers 1 to see the worker's error)"
        ) from None
    except BaseException:
        _stop(pool)  # an error or Ctrl-C: do not wait for the other units to finish
        raise
    pool.shutdown(wait=True)


def _stop(pool: ProcessPoolExecutor) -> None:
    # The executor has no terminate(); its worker processes are in the (private) _processes.
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
