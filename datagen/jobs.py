"""Run a dataset job: plan (resume), produce rows on a backend, merge atomically.

The parts: :mod:`datagen.locking` (the shards directory, its lock and manifest),
:mod:`datagen.units` (units of sample indices), :mod:`datagen.pool` (the local process
pool), :mod:`datagen.ray_backend` (Ray), :mod:`datagen.writer` (shards and the merge),
:mod:`datagen.provenance` (the file attributes).

Layout on disk while a job runs (``OUT`` is the requested file)::

    OUT.shards/job.json        the job identity; a rerun with another identity is refused
    OUT.shards/.lock           flock'ed by the running job (two jobs cannot share OUT)
    OUT.shards/shard-XXXX.h5   rows of one unit of sample indices, committed row by row
    OUT.tmp                    the merge target, os.replace-d onto OUT when complete

Resume: a rerun of the same command scans the shards, keeps every committed readable row,
produces only the missing sample indices, then merges all of them in index order. The
merged file's rows do not depend on the shard layout, the worker count or the backend.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from tqdm import tqdm

from datagen.errors import DatasetError
from datagen.locking import check_existing_output, check_manifest, locked, shards_dir
from datagen.pool import run_local
from datagen.provenance import file_attrs
from datagen.sample import JobSpec
from datagen.units import Unit, plan_units, spec_columns
from datagen.writer import merge, scan_shards
from f2f.errors import F2FError

__all__ = [
    "DEFAULT_SHARD_SIZE", "Backend", "JobResult", "Unit", "plan_units", "run_job",
    "shards_dir", "spec_columns",
]

log = logging.getLogger(__name__)

Backend = Literal["local", "ray"]
DEFAULT_SHARD_SIZE = 50  # samples per shard at most (a corrupt shard costs at most this)


@dataclass(frozen=True)
class JobResult:
    """What a job did, for the log line and the benchmark."""

    out: Path
    n: int
    produced: int  # samples produced by this run (0 when OUT was already complete)
    produce_s: float  # wall seconds producing samples (all workers)
    merge_s: float  # wall seconds of the merge
    write_s: float  # worker seconds spent writing shard rows (sum over shards)
    compute_s: float  # worker seconds spent simulating (sum over shards)
    bytes: int  # size of OUT

    @property
    def samples_per_s(self) -> float:
        total = self.produce_s + self.merge_s
        return self.produced / total if total > 0 else float("nan")

    @property
    def bytes_per_sample(self) -> float:
        return self.bytes / self.n

    @property
    def write_share(self) -> float:
        """Share of the job's time spent writing: shard rows plus merge, over all time."""
        work = self.compute_s + self.write_s
        if work <= 0:
            return float("nan")
        # Worker time is spread over the workers; the merge runs alone after them.
        workers_wall = self.produce_s
        write_wall = workers_wall * self.write_s / work + self.merge_s
        return write_wall / (workers_wall + self.merge_s)


def run_job(
    spec: JobSpec,
    out: Path,
    *,
    workers: int | None = None,
    backend: Backend = "local",
    overwrite: bool = False,
    progress: bool = True,
    keep_shards: bool = False,
    shard_size: int = DEFAULT_SHARD_SIZE,
    ray_address: str | None = None,
) -> JobResult:
    """Generate ``spec`` into ``out`` (resuming from its shards); see the module docstring.

    Raises:
        DatasetError: ``out`` or its shards belong to another job, or a worker failed.
    """
    out = Path(out)
    workers = workers or os.cpu_count() or 1
    key_json = json.dumps(spec.key(), sort_keys=True)
    directory = shards_dir(out)
    tmp = out.with_name(out.name + ".tmp")
    if overwrite:
        if out.exists():
            out.unlink()
        tmp.unlink(missing_ok=True)
        if directory.exists():
            shutil.rmtree(directory)
    if check_existing_output(out, key_json):
        log.info("%s already holds this dataset (%d samples): nothing to do", out, spec.n)
        if directory.exists() and not keep_shards:  # killed after the merge's os.replace
            shutil.rmtree(directory, ignore_errors=True)
        return JobResult(out, spec.n, 0, 0.0, 0.0, 0.0, 0.0, out.stat().st_size)
    out.parent.mkdir(parents=True, exist_ok=True)
    directory.mkdir(exist_ok=True)
    cols = spec_columns(spec)
    with locked(directory):
        check_manifest(directory, key_json)
        where, _ = scan_shards(directory, cols, key_json)
        pending = [i for i in range(spec.n) if i not in where]
        if where:
            log.info("resuming %s: %d of %d samples already done", out, len(where), spec.n)
        if backend == "ray":
            from datagen.ray_backend import RAY_UNIT

            shard_size = min(shard_size, RAY_UNIT)  # a task's rows are held in memory at once
        units = plan_units(pending, directory, workers, shard_size)
        t0 = time.perf_counter()
        with tqdm(total=spec.n, initial=spec.n - len(pending), unit="sample", desc="generate",
                  disable=not progress, dynamic_ncols=True, smoothing=0.1) as bar:
            try:
                if backend == "local":
                    run_local(spec, units, key_json, workers, bar)
                elif backend == "ray":
                    from datagen.ray_backend import run_ray

                    run_ray(spec, units, key_json, bar, address=ray_address)
                else:
                    raise DatasetError(f"unknown backend {backend!r}; use 'local' or 'ray'")
            except F2FError:
                raise
            except (OSError, RuntimeError, ValueError) as e:
                raise DatasetError(
                    f"generation stopped: {type(e).__name__}: {e}. The committed samples are "
                    f"kept in {directory}; rerun the same command to resume"
                ) from e
        produce_s = time.perf_counter() - t0
        where, shard_rows = scan_shards(directory, cols, key_json)
        merge_s = merge(where, spec.n, out, cols, spec.compression, file_attrs(spec, key_json))
    write_s = sum(s.write_s for s in shard_rows)
    compute_s = sum(s.compute_s for s in shard_rows)
    if not keep_shards:
        shutil.rmtree(directory, ignore_errors=True)
    res = JobResult(out, spec.n, len(pending), produce_s, merge_s, write_s, compute_s,
                    out.stat().st_size)
    log.info(
        "wrote %d samples to %s (%d produced now) in %.1f s: %.2f samples/s, %.0f bytes/sample, "
        "%.1f%% of the time writing", spec.n, out, res.produced, produce_s + merge_s,
        res.samples_per_s, res.bytes_per_sample, 100 * res.write_share,
    )
    return res
