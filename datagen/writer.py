"""Shard files (one per unit of work, per-sample commit) and the atomic merge.

A worker writes the rows of one unit of sample indices into ``OUT.shards/shard-XXXX.h5``.
After each row it resizes every dataset, writes the row, then bumps the root attribute
``n_committed`` and flushes, so a SIGKILL loses at most the row in flight: rows at or
beyond ``n_committed`` are ignored on resume. A shard closed cleanly has ``closed=True``;
on resume a shard that was not closed has every committed row read back (the chunks carry
Fletcher-32 checksums), a shard that does not open at all is deleted and its samples redone.

:func:`merge` copies the rows in sample-index order into ``OUT.h5.tmp`` (image chunks are
copied compressed, byte for byte, with ``read_direct_chunk``/``write_direct_chunk``) and
then ``os.replace``-s it onto ``OUT``: the final file appears whole or not at all.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from datagen.errors import DatasetError
from datagen.layout import ATTR_DETERMINISTIC, ATTR_NAMES, NAMED_COLUMNS, SAMPLES, Column

log = logging.getLogger(__name__)

SHARD_GLOB = "shard-*.h5"
ATTR_COMMITTED = "n_committed"
ATTR_CLOSED = "closed"
ATTR_SHARD_KEY = "job_key"
ATTR_WRITE_S = "write_s"  # wall seconds spent inside ShardWriter.append
ATTR_COMPUTE_S = "compute_s"  # wall seconds spent producing the rows (reported by the caller)
COMPRESSIONS = ("lzf", "gzip", "none")
GZIP_LEVEL = 4


def filter_kwargs(compression: str) -> dict[str, Any]:
    """h5py dataset keywords for a compression name (one of :data:`COMPRESSIONS`)."""
    if compression == "lzf":
        return {"compression": "lzf", "shuffle": False, "fletcher32": True}
    if compression == "gzip":
        return {"compression": "gzip", "compression_opts": GZIP_LEVEL, "fletcher32": True}
    if compression == "none":
        return {"fletcher32": True}
    raise DatasetError(f"unknown compression {compression!r}; use one of {COMPRESSIONS}")


def _column_kwargs(c: Column, compression: str) -> dict[str, Any]:
    # Strings are variable length: HDF5 cannot filter their heap, keep them unfiltered.
    return {} if c.dtype == "str" else filter_kwargs(compression)


def _set_column_attrs(ds: h5py.Dataset, c: Column) -> None:
    ds.attrs["doc"] = c.doc
    ds.attrs[ATTR_DETERMINISTIC] = c.deterministic
    if c.name in NAMED_COLUMNS:
        ds.attrs[ATTR_NAMES] = list(NAMED_COLUMNS[c.name])


class ShardWriter:
    """Append rows to a new shard file, committing (flushing) after every row."""

    def __init__(self, path: Path, cols: tuple[Column, ...], compression: str, job_key: str):
        self.path = Path(path)
        self.cols = cols
        tmp_ok = not self.path.exists()
        if not tmp_ok:
            raise DatasetError(f"shard {self.path} already exists; refusing to overwrite it")
        self.f = h5py.File(self.path, "w")
        self.f.attrs[ATTR_SHARD_KEY] = job_key
        self.f.attrs[ATTR_COMMITTED] = 0
        self.f.attrs[ATTR_CLOSED] = False
        self.f.attrs[ATTR_WRITE_S] = 0.0
        self.f.attrs[ATTR_COMPUTE_S] = 0.0
        g = self.f.create_group(SAMPLES)
        self.ds: dict[str, h5py.Dataset] = {}
        for c in cols:
            ds = g.create_dataset(
                c.name, shape=(0, *c.shape), maxshape=(None, *c.shape), dtype=c.h5_dtype,
                chunks=(c.chunk_rows(), *c.shape), **_column_kwargs(c, compression),
            )
            _set_column_attrs(ds, c)
            self.ds[c.name] = ds
        self.n = 0
        self.write_s = 0.0
        self.compute_s = 0.0
        self.f.flush()

    def append(self, row: Mapping[str, Any], compute_s: float = 0.0) -> None:
        """Write one row and commit it (the row survives a SIGKILL once this returns)."""
        t0 = time.perf_counter()
        n = self.n
        for c in self.cols:
            ds = self.ds[c.name]
            ds.resize(n + 1, axis=0)
            ds[n] = row[c.name]
        self.n = n + 1
        self.compute_s += compute_s
        self.write_s += time.perf_counter() - t0
        self.f.attrs[ATTR_WRITE_S] = self.write_s
        self.f.attrs[ATTR_COMPUTE_S] = self.compute_s
        self.f.attrs[ATTR_COMMITTED] = self.n  # the commit point
        self.f.flush()

    def close(self) -> None:
        if self.f.id.valid:
            self.f.attrs[ATTR_CLOSED] = True
            self.f.close()

    def __enter__(self) -> ShardWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class ShardRows:
    """The committed, readable rows of one shard: ``row`` positions of ``indices``."""

    path: Path
    indices: dict[int, int]  # sample index -> row in this shard
    write_s: float
    compute_s: float


def read_row(g: h5py.Group, cols: Iterable[Column], r: int) -> dict[str, Any]:
    """Row ``r`` of group ``g`` (reading it verifies its chunks' checksums)."""
    return {c.name: g[c.name][r] for c in cols}


def scan_shard(path: Path, cols: tuple[Column, ...], job_key: str) -> ShardRows | None:
    """The good rows of one shard, or None when the shard cannot be used (it is then removed).

    Raises:
        DatasetError: the shard belongs to another job (different preset/config).
    """
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        log.warning("shard %s is unreadable (%s): removing it, its samples will be redone",
                    path, e)
        path.unlink(missing_ok=True)
        return None
    with f:
        try:
            key = str(f.attrs.get(ATTR_SHARD_KEY, ""))
            if key != job_key:
                raise DatasetError(
                    f"shard {path} was written by a different job (preset, seed or config "
                    "differ); rerun with --overwrite to discard it, or use another --out"
                )
            n = int(f.attrs.get(ATTR_COMMITTED, 0))
            closed = bool(f.attrs.get(ATTR_CLOSED, False))
            g = f[SAMPLES]
            lengths = {c.name: g[c.name].shape[0] for c in cols}
            n = min(n, *lengths.values())
            idx = np.asarray(g["sample_index"][:n], dtype=np.int64)
            good: dict[int, int] = {}
            for r in range(n):
                if not closed:
                    try:
                        read_row(g, cols, r)
                    except (OSError, ValueError, KeyError) as e:
                        log.warning("shard %s row %d unreadable (%s): redoing it", path, r, e)
                        continue
                good.setdefault(int(idx[r]), r)
            write_s = float(f.attrs.get(ATTR_WRITE_S, 0.0))
            compute_s = float(f.attrs.get(ATTR_COMPUTE_S, 0.0))
        except (OSError, KeyError, ValueError) as e:
            log.warning("shard %s is damaged (%s): removing it, its samples will be redone",
                        path, e)
            f.close()
            path.unlink(missing_ok=True)
            return None
    if not closed:
        log.info("shard %s was interrupted: keeping its %d good rows", path.name, len(good))
    return ShardRows(path, good, write_s, compute_s)


def scan_shards(
    shard_dir: Path, cols: tuple[Column, ...], job_key: str
) -> tuple[dict[int, tuple[Path, int]], list[ShardRows]]:
    """Map every committed sample index to (shard, row) over all shards of ``shard_dir``."""
    where: dict[int, tuple[Path, int]] = {}
    shards: list[ShardRows] = []
    for path in sorted(Path(shard_dir).glob(SHARD_GLOB)):
        s = scan_shard(path, cols, job_key)
        if s is None:
            continue
        shards.append(s)
        for i, r in s.indices.items():
            where.setdefault(i, (s.path, r))
    return where, shards


def next_shard_number(shard_dir: Path) -> int:
    nums = [int(p.stem.split("-")[1]) for p in Path(shard_dir).glob(SHARD_GLOB)
            if p.stem.split("-")[1].isdigit()]
    return max(nums, default=-1) + 1


def shard_path(shard_dir: Path, number: int) -> Path:
    return Path(shard_dir) / f"shard-{number:04d}.h5"


def merge(
    where: Mapping[int, tuple[Path, int]],
    n: int,
    out: Path,
    cols: tuple[Column, ...],
    compression: str,
    attrs: Mapping[str, Any],
    progress: Callable[[int], None] | None = None,
) -> float:
    """Write samples ``0..n-1`` from their shards into ``out`` atomically; return seconds.

    Raises:
        DatasetError: a sample index is missing from the shards.
    """
    missing = [i for i in range(n) if i not in where]
    if missing:
        raise DatasetError(
            f"cannot merge: {len(missing)} samples missing from the shards (first: "
            f"{missing[:5]}); rerun the same command to produce them"
        )
    t0 = time.perf_counter()
    out = Path(out)
    tmp = out.with_name(out.name + ".tmp")
    tmp.unlink(missing_ok=True)
    by_shard: dict[Path, list[tuple[int, int]]] = {}
    for i in range(n):
        p, r = where[i]
        by_shard.setdefault(p, []).append((i, r))
    files = {p: h5py.File(p, "r") for p in by_shard}
    try:
        with h5py.File(tmp, "w") as fo:
            for k, v in attrs.items():
                fo.attrs[k] = v
            g = fo.create_group(SAMPLES)
            for c in cols:
                ds = g.create_dataset(
                    c.name, shape=(n, *c.shape), dtype=c.h5_dtype,
                    chunks=(c.chunk_rows(n), *c.shape), **_column_kwargs(c, compression),
                )
                _set_column_attrs(ds, c)
                if c.kind == "image":
                    continue
                data = np.empty((n, *c.shape), dtype=object if c.dtype == "str" else c.dtype)
                for p, pairs in by_shard.items():
                    src = files[p][SAMPLES][c.name]
                    rows = np.asarray([r for _, r in pairs])
                    vals = src[: int(rows.max()) + 1][rows]
                    data[np.asarray([i for i, _ in pairs])] = vals
                ds[...] = data
            for done, i in enumerate(range(n)):
                p, r = where[i]
                src_g = files[p][SAMPLES]
                for c in cols:
                    if c.kind != "image":
                        continue
                    zeros = (0,) * len(c.shape)  # one chunk per sample, whatever its rank
                    mask, chunk = src_g[c.name].id.read_direct_chunk((r, *zeros))
                    g[c.name].id.write_direct_chunk((i, *zeros), chunk, mask)
                if progress is not None and (done + 1) % 64 == 0:
                    progress(64)
            if progress is not None and n % 64:
                progress(n % 64)
    finally:
        for f in files.values():
            f.close()
    os.replace(tmp, out)
    return time.perf_counter() - t0
