"""Ray backend: one ``@ray.remote`` task per unit of sample indices, rows back to the driver.

Tasks return their rows (numpy arrays travel through Ray's object store) and the driver
commits them into the same shard files the local backend writes, so resume, merge and the
bytes of every sample are the same as with ``--backend local``; worker nodes need no shared
file system. Each Ray worker process keeps one simulator (:func:`datagen.sample.maker_for`).

Install with ``pip install 'f2f[ray]'``. Without ``--ray-address`` (or ``RAY_ADDRESS``) a
local Ray instance is started; an already initialized Ray (``ray.init(...)`` in the caller)
is used as is.
"""

from __future__ import annotations

import logging
import os
import time
from typing import TYPE_CHECKING, Any

from datagen import schema
from datagen.errors import DatasetError
from datagen.provenance import shard_attrs
from datagen.sample import JobSpec, maker_for
from datagen.units import Unit, spec_columns
from datagen.writer import ShardWriter
from f2f.errors import F2FError

if TYPE_CHECKING:
    from tqdm import tqdm

log = logging.getLogger(__name__)

RAY_UNIT = 8  # samples per Ray task (run_job plans units this small): bounds rows in flight


class RayMissingError(F2FError, ImportError):
    """Ray is not installed."""


def import_ray() -> Any:
    """``import ray`` with an error that names the fix."""
    try:
        import ray
    except ImportError:
        raise RayMissingError(
            "the Ray backend needs Ray: pip install 'f2f[ray]' (or use --backend local)"
        ) from None
    return ray


def connect(address: str | None = None) -> Any:
    """``ray``, initialized: an already initialized Ray as is, else the cluster at
    ``address`` (or ``RAY_ADDRESS``), else a new local instance."""
    ray = import_ray()
    if not ray.is_initialized():
        ray.init(address=address or os.environ.get("RAY_ADDRESS") or None,
                 include_dashboard=False, log_to_driver=False)
    return ray


def produce_rows(spec: JobSpec, indices: tuple[int, ...]) -> list[tuple[dict[str, Any], float]]:
    """The rows of ``indices`` and the seconds each took (runs inside a Ray worker)."""
    maker = maker_for(spec)
    rows = []
    for i in indices:
        t0 = time.perf_counter()
        rows.append((maker.make(i), time.perf_counter() - t0))
    return rows


def run_ray(spec: JobSpec, units: list[Unit], key_json: str, bar: tqdm,
            address: str | None = None) -> None:
    """Produce ``units`` on Ray, committing every returned row to its unit's shard."""
    ray = connect(address)
    remote = ray.remote(produce_rows)
    spec_ref = ray.put(spec)
    cols = spec_columns(spec)  # the scene's own columns (the forest's), as the local pool
    cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
    todo = list(units)
    running: dict[Any, Unit] = {}
    while todo or running:
        while todo and len(running) < 2 * cpus:
            u = todo.pop(0)
            running[remote.remote(spec_ref, u.indices)] = u
        done, _ = ray.wait(list(running), num_returns=1)
        ref = done[0]
        u = running.pop(ref)
        try:
            rows = ray.get(ref)
        except ray.exceptions.RayError as e:
            for r in running:
                ray.cancel(r)
            raise DatasetError(
                f"a Ray task failed on samples {u.indices[0]}..{u.indices[-1]}: {e}; the "
                "committed samples are kept, rerun the same command to resume"
            ) from e
        with ShardWriter(u.path, cols, spec.compression, key_json, shard_attrs(spec)) as w:
            for row, compute_s in rows:
                schema.check_row(row, cols)
                w.append(row, compute_s=compute_s)
                bar.update(1)
