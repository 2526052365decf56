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
produces only the missing sample indices, verifies every row the merge will copy
(regenerating one that fails), then merges all of them in index order. The merged file's
rows do not depend on the shard layout, the worker count or the backend.
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from tqdm import tqdm

from datagen import layout
from datagen.errors import DatasetError
from datagen.locking import check_existing_output, check_manifest, clear, locked, shards_dir
from datagen.pool import run_local
from datagen.provenance import file_attrs, merged_source, recorded_source
from datagen.sample import JobSpec
from datagen.units import Unit, plan_units, spec_columns
from datagen.writer import merge, scan_shards, verify_rows
from f2f.errors import F2FError, InvalidParameterError
from f2f.paths import output_file

__all__ = [
    "DEFAULT_SHARD_SIZE", "Backend", "JobResult", "Unit", "plan_units", "run_job",
    "shards_dir", "spec_columns",
]

log = logging.getLogger(__name__)

Backend = Literal["local", "ray"]
DEFAULT_SHARD_SIZE = 50  # samples per shard at most (a corrupt shard costs at most this)
MAX_REPAIRS = 3  # rounds of regenerating rows that fail verification before giving up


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
    out: str | os.PathLike[str],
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

    Every option is checked before anything is created. Nothing is deleted before the job's
    lock is held: ``overwrite`` discards OUT and the shards of a job that is not running and
    is refused like any second writer while one is.

    Raises:
        InvalidParameterError: a bad ``out`` (empty, a directory, not writable, under
            /proc...), ``workers`` or ``shard_size`` below 1.
        DatasetError: ``out`` or its shards belong to another job, another job holds the
            lock, a worker failed, or a write failed (the message names the cause).
    """
    out = output_file(out, "--out")
    workers = (os.cpu_count() or 1) if workers is None else workers
    if workers < 1:
        raise InvalidParameterError(f"--workers must be at least 1, got {workers}")
    if shard_size < 1:
        raise InvalidParameterError(f"--shard-size must be at least 1, got {shard_size}")
    if backend not in ("local", "ray"):
        raise InvalidParameterError(f"unknown backend {backend!r}; use 'local' or 'ray'")
    key_json = json.dumps(spec.key(), sort_keys=True)
    directory = shards_dir(out)
    tmp = out.with_name(out.name + ".tmp")
    if not overwrite and check_existing_output(out, key_json):
        log.info("%s already holds this dataset (%d samples): nothing to do", out, spec.n)
        if directory.exists() and not keep_shards:  # killed after the merge's os.replace
            try:
                with locked(directory):
                    clear(directory, keep_lock=False)
                    directory.rmdir()
            except (DatasetError, OSError):
                pass  # another job holds it, or it vanished: not ours to clean
        return JobResult(out, spec.n, 0, 0.0, 0.0, 0.0, 0.0, out.stat().st_size)
    cols = spec_columns(spec)
    if backend == "ray":
        from datagen.ray_backend import RAY_UNIT

        shard_size = min(shard_size, RAY_UNIT)  # a task's rows are held in memory at once
    with locked(directory):
        if overwrite:
            out.unlink(missing_ok=True)
            tmp.unlink(missing_ok=True)
            clear(directory)
        check_manifest(directory, key_json)
        where, _ = scan_shards(directory, cols, key_json)
        pending = [i for i in range(spec.n) if i not in where]
        if where:
            log.info("resuming %s: %d of %d samples already done", out, len(where), spec.n)
        t0 = time.perf_counter()
        produced = 0
        bad: set[tuple[Path, int]] = set()  # (shard, row) that failed verification
        verified: set[int] = set()
        found: dict[int, str] = {}
        with tqdm(total=spec.n, initial=spec.n - len(pending), unit="sample", desc="generate",
                  disable=not progress, dynamic_ncols=True, smoothing=0.1) as bar:
            for _ in range(MAX_REPAIRS + 1):
                produced += len(pending)
                _produce(spec, plan_units(pending, directory, workers, shard_size), key_json,
                         workers, backend, ray_address, directory, bar)
                where, shard_rows = scan_shards(directory, cols, key_json, exclude=bad)
                pending = [i for i in range(spec.n) if i not in where]
                if pending:  # rows lost since the first scan (a shard found damaged)
                    continue
                found = verify_rows(where, cols, [i for i in where if i not in verified])
                verified.update(i for i in where if i not in found)
                if not found:
                    break
                for i, why in sorted(found.items()):
                    log.warning("%s: not copied into %s; regenerating sample %d", why, out, i)
                    bad.add(where[i])
                pending = sorted(found)
                bar.reset(total=spec.n)
                bar.update(spec.n - len(pending))
            else:
                what = (f"samples {pending[:5]} are still missing" if pending else
                        f"samples {sorted(found)[:5]} still fail verification")
                raise DatasetError(
                    f"{what} after {MAX_REPAIRS} regenerations (is the disk failing?); the good "
                    f"samples are kept in {directory}: check the disk, then rerun the same "
                    "command to resume"
                )
        produce_s = time.perf_counter() - t0
        attrs = file_attrs(spec, key_json)
        if layout.ATTR_SOURCE in attrs:  # the source of the shards' rows, not only this run's
            attrs[layout.ATTR_SOURCE] = merged_source(shard_sources(where))
        merge_s = merge(where, spec.n, out, cols, spec.compression, attrs,
                        finish=getattr(spec, "finish_file", None))
        if not keep_shards:  # with the lock held: no other job can have started in it
            clear(directory, keep_lock=False)
            directory.rmdir()
    write_s = sum(s.write_s for s in shard_rows)
    compute_s = sum(s.compute_s for s in shard_rows)
    res = JobResult(out, spec.n, produced, produce_s, merge_s, write_s, compute_s,
                    out.stat().st_size)
    log.info(
        "wrote %d samples to %s (%d produced now) in %.1f s: %.2f samples/s, %.0f bytes/sample, "
        "%.1f%% of the time writing", spec.n, out, res.produced, produce_s + merge_s,
        res.samples_per_s, res.bytes_per_sample, 100 * res.write_share,
    )
    return res


def shard_sources(where: dict[int, tuple[Path, int]]) -> list[str | None]:
    """The ``source_fingerprint`` of every shard the merged rows come from (None: a shard
    written before it was recorded)."""
    return [recorded_source(p) for p in sorted({p for p, _ in where.values()})]


def _produce(spec: JobSpec, units: list[Unit], key_json: str, workers: int, backend: Backend,
             ray_address: str | None, directory: Path, bar: tqdm) -> None:
    """Produce ``units`` on ``backend``; an error that is not f2f's names the resume."""
    if not units:
        return
    try:
        if backend == "local":
            run_local(spec, units, key_json, workers, bar)
        else:
            from datagen.ray_backend import run_ray

            run_ray(spec, units, key_json, bar, address=ray_address)
    except F2FError:
        raise
    except (OSError, RuntimeError, ValueError) as e:
        raise DatasetError(
            f"generation stopped: {type(e).__name__}: {e}. The committed samples are "
            f"kept in {directory}; rerun the same command to resume"
        ) from e
