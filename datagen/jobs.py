"""Run a dataset job: plan (resume), produce rows on a backend, merge atomically.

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

import fcntl
import json
import logging
import math
import multiprocessing as mp
import os
import queue as queue_mod
import shutil
import subprocess
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any, Literal

import h5py
from tqdm import tqdm

from datagen import schema
from datagen.errors import DatasetError
from datagen.sample import SEED_RULE, JobSpec, maker_for
from datagen.writer import (
    ShardWriter,
    merge,
    next_shard_number,
    scan_shards,
    shard_path,
)
from f2f.errors import F2FError
from sim.config import to_dict
from sim.gl import renderer_info

log = logging.getLogger(__name__)

Backend = Literal["local", "ray"]
DEFAULT_SHARD_SIZE = 50  # samples per shard at most (a corrupt shard costs at most this)
MANIFEST = "job.json"
LOCK = ".lock"


@dataclass(frozen=True)
class Unit:
    """A unit of work: sample indices written into one new shard file."""

    path: Path
    indices: tuple[int, ...]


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


def shards_dir(out: Path) -> Path:
    return out.with_name(out.name + ".shards")


def package_versions() -> dict[str, str]:
    """Versions of the packages a dataset depends on (without importing torch or ray)."""
    names = {
        "mujoco": "mujoco", "mink": "mink", "ompl": "ompl", "cv2": "opencv-python-headless",
        "numpy": "numpy", "h5py": "h5py", "torch": "torch", "f2f": "f2f", "ray": "ray",
        "dm_env": "dm-env", "scipy": "scipy", "sklearn": "scikit-learn",
    }
    out: dict[str, str] = {}
    for key, dist in names.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    if "cv2" not in out:
        try:
            import cv2

            out["cv2"] = str(cv2.__version__)
        except ImportError:
            pass
    out["hdf5"] = h5py.version.hdf5_version
    return out


def git_commit() -> str:
    """The f2f source tree's commit (``+dirty`` when it has local changes), or ``unknown``."""
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True, timeout=10,
                               check=False).stdout
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty.strip() else "")


def scene_mjcf(spec: JobSpec) -> str:
    """The scene's MJCF.

    ``sim.panda.scene.scene_xml(cfg)`` (the compiled spec's XML) when the simulator provides
    it; otherwise the static MJCF of ``assets/panda`` that ``build_scene`` starts from (the
    objects it adds follow from the ``config`` attribute).
    """
    from sim.panda import scene

    to_xml = getattr(scene, "scene_xml", None)
    if to_xml is not None:
        return str(to_xml(spec.panda))
    from sim.panda import constants

    text = Path(constants.PANDA_XML).read_text()
    return (f"<!-- static MJCF {Path(constants.PANDA_XML).name}; sim.panda.scene.build_scene "
            "adds the cubes and cylinders from the config attribute -->\n" + text)


def file_attrs(spec: JobSpec, key_json: str) -> dict[str, Any]:
    config = {"job": {k: v for k, v in spec.key().items() if k != "panda"},
              "panda": to_dict(spec.panda)}
    return {
        schema.ATTR_SCHEMA: schema.SCHEMA_VERSION,
        schema.ATTR_N: spec.n,
        schema.ATTR_CONFIG: json.dumps(config, sort_keys=True),
        schema.ATTR_JOB_KEY: key_json,
        schema.ATTR_VERSIONS: json.dumps({**package_versions(), **renderer_info()},
                                         sort_keys=True),
        schema.ATTR_GIT: git_commit(),
        schema.ATTR_MJCF: scene_mjcf(spec),
        schema.ATTR_PRESET: spec.preset,
        schema.ATTR_SEED: spec.seed,
        schema.ATTR_SEED_RULE: SEED_RULE,
        schema.ATTR_CREATED: datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }


def spec_columns(spec: JobSpec) -> tuple[schema.Column, ...]:
    return schema.columns(spec.height, spec.width, spec.wmax)


def _fix() -> str:
    return "rerun with --overwrite to replace it, or choose another --out"


def _check_existing_output(out: Path, key_json: str) -> bool:
    """True when ``out`` already holds this job's complete dataset."""
    if not out.exists():
        return False
    try:
        with h5py.File(out, "r") as f:
            key = str(f.attrs.get(schema.ATTR_JOB_KEY, ""))
    except OSError as e:
        raise DatasetError(
            f"{out} exists but is not a readable f2f dataset ({e}); {_fix()}"
        ) from None
    if key != key_json:
        raise DatasetError(
            f"{out} already holds a different dataset (preset, seed, n or config differ); {_fix()}"
        )
    return True


@contextmanager
def _locked(directory: Path) -> Iterator[None]:
    fd = os.open(directory / LOCK, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise DatasetError(
                f"another f2f generate is writing into {directory}; wait for it, or use "
                "another --out"
            ) from None
        yield
    finally:
        os.close(fd)


def _check_manifest(directory: Path, key_json: str) -> None:
    path = directory / MANIFEST
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            old = None
        if old != json.loads(key_json):
            raise DatasetError(
                f"{directory} holds the unfinished shards of a different job (preset, seed, n "
                f"or config differ from this command); {_fix()}"
            )
        return
    tmp = path.with_suffix(".tmp")
    tmp.write_text(key_json)
    os.replace(tmp, path)


def plan_units(pending: list[int], directory: Path, workers: int, shard_size: int) -> list[Unit]:
    """Split ``pending`` into units of at most ``shard_size``, enough to keep workers busy."""
    if not pending:
        return []
    size = max(1, min(shard_size, math.ceil(len(pending) / (2 * max(1, workers)))))
    first = next_shard_number(directory)
    return [
        Unit(shard_path(directory, first + k), tuple(pending[s : s + size]))
        for k, s in enumerate(range(0, len(pending), size))
    ]


# ---------------------------------------------------------------------------- local backend

_W_SPEC: JobSpec | None = None
_W_QUEUE: Any = None
_W_PARENT: int = 0


def write_unit(spec: JobSpec, unit: Unit, key_json: str, on_row: Any = None) -> int:
    """Produce ``unit``'s samples into its shard, committing each row; return rows written."""
    maker = maker_for(spec)
    cols = spec_columns(spec)
    with ShardWriter(unit.path, cols, spec.compression, key_json) as w:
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


# ---------------------------------------------------------------------------- the job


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
    if _check_existing_output(out, key_json):
        log.info("%s already holds this dataset (%d samples): nothing to do", out, spec.n)
        if directory.exists() and not keep_shards:  # killed after the merge's os.replace
            shutil.rmtree(directory, ignore_errors=True)
        return JobResult(out, spec.n, 0, 0.0, 0.0, 0.0, 0.0, out.stat().st_size)
    out.parent.mkdir(parents=True, exist_ok=True)
    directory.mkdir(exist_ok=True)
    cols = spec_columns(spec)
    with _locked(directory):
        _check_manifest(directory, key_json)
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
