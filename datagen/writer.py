"""Shard files (one per unit of work, per-sample commit) and the verified, atomic merge.

A worker writes the rows of one unit of sample indices into ``OUT.shards/shard-XXXX.h5``.
After each row it resizes every dataset, writes the row, then bumps the root attribute
``n_committed`` and flushes, so a SIGKILL loses at most the row in flight: rows at or
beyond ``n_committed`` are ignored on resume. A shard closed cleanly has ``closed=True``;
on resume a shard that was not closed has every committed row read back (the chunks carry
Fletcher-32 checksums), a shard that does not open at all is deleted and its samples redone.

Write failures (a full disk, a file-size limit) end in one :class:`DatasetError` naming the
cause: shards and the merge target are opened without a chunk cache, so a failed write
leaves no pending chunk that closing the file would write again (with a cache, HDF5 retries
the write on close, fails, and crashes when the datasets are freed). A shard cut short that
way records an end of file beyond its real end; on resume it is padded to that length and
its committed rows are read back like any interrupted shard's.

:func:`verify_rows` checks what the merge will copy (every image chunk against its
Fletcher-32 checksum, every small column by reading it); :func:`merge` copies the rows in
sample-index order into ``OUT.tmp`` (image chunks compressed, byte for byte, with
``read_direct_chunk``/``write_direct_chunk``; small columns in blocks of rows), syncs it
and ``os.replace``-s it onto ``OUT``: the final file appears whole or not at all.
"""

from __future__ import annotations

import errno
import fcntl
import logging
import os
import re
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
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
# Files this module writes have no chunk cache: every chunk goes to disk when it is written,
# so a failed write leaves nothing that closing the file would try to write again.
NO_CACHE = {"rdcc_nbytes": 0}
MERGE_BLOCK = 4096  # rows of a small column copied at once (a multiple of every chunk size)
BUSY_WAIT_S = 5.0  # how long a scan waits for another process to close a shard
RETRY = "rerun the same command to resume"


class ShardBusyError(DatasetError):
    """A shard is open (HDF5-locked) in another process: it is being written, never corrupt."""


def write_cause(e: BaseException) -> str:
    """The cause of a failed write in words (errno from the OSError or HDF5's message)."""
    code = getattr(e, "errno", None)
    if not code:
        m = re.search(r"errno = (\d+)", str(e))
        code = int(m.group(1)) if m else None
    if code == errno.EFBIG:
        return "the file-size limit was reached ([Errno 27] File too large; see ulimit -f)"
    if code == errno.ENOSPC:
        return "the disk is full ([Errno 28] No space left on device)"
    if code == errno.EDQUOT:
        return "the disk quota is used up ([Errno 122] Disk quota exceeded)"
    if code:
        return f"[Errno {code}] {os.strerror(code)}"
    return str(e).splitlines()[0] if str(e) else type(e).__name__


@contextmanager
def _quiet_dealloc() -> Iterator[None]:
    """Log (instead of printing) errors h5py reports while freeing a failed file's objects."""
    previous = sys.unraisablehook

    def hook(u: Any) -> None:
        log.debug("while closing a failed HDF5 file: %s", u.exc_value)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous


def _drop(f: h5py.File | None) -> None:
    """Close ``f`` after a failed write, ignoring the errors the failure left behind."""
    if f is None:
        return
    with _quiet_dealloc():
        try:
            f.close()
        except (OSError, RuntimeError, ValueError):
            pass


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
    """Append rows to a new shard file, committing (flushing) after every row.

    Raises:
        DatasetError: the shard exists already, or a write failed (the message names the
            cause; the rows committed before it stay readable for the resume).
    """

    def __init__(self, path: Path, cols: tuple[Column, ...], compression: str, job_key: str,
                 attrs: Mapping[str, Any] | None = None):
        self.path = Path(path)
        self.cols = cols
        self.n = 0
        self.write_s = 0.0
        self.compute_s = 0.0
        self.ds: dict[str, h5py.Dataset] = {}
        self.f: h5py.File | None = None
        if self.path.exists():
            raise DatasetError(f"shard {self.path} already exists; refusing to overwrite it")
        try:
            self.f = h5py.File(self.path, "w", **NO_CACHE)
            self.f.attrs[ATTR_SHARD_KEY] = job_key
            self.f.attrs[ATTR_COMMITTED] = 0
            self.f.attrs[ATTR_CLOSED] = False
            self.f.attrs[ATTR_WRITE_S] = 0.0
            self.f.attrs[ATTR_COMPUTE_S] = 0.0
            for k, v in (attrs or {}).items():  # what made the rows (provenance.shard_attrs)
                self.f.attrs[k] = v
            g = self.f.create_group(SAMPLES)
            for c in cols:
                ds = g.create_dataset(
                    c.name, shape=(0, *c.shape), maxshape=(None, *c.shape),
                    dtype=c.h5_dtype, chunks=(c.chunk_rows(), *c.shape),
                    **_column_kwargs(c, compression),
                )
                _set_column_attrs(ds, c)
                self.ds[c.name] = ds
            self.f.flush()
        except (OSError, RuntimeError) as e:
            raise self._failed("start a new shard", e) from None

    def _failed(self, what: str, e: BaseException) -> DatasetError:
        """Abandon the file without writing again; the error to raise."""
        self.ds.clear()  # datasets first: freeing them after the file is what crashes
        f, self.f = self.f, None
        _drop(f)
        return DatasetError(
            f"cannot {what} in {self.path}: {write_cause(e)}; the samples saved so far are "
            f"kept: make room (free disk space or raise the limit), then {RETRY}"
        )

    def append(self, row: Mapping[str, Any], compute_s: float = 0.0) -> None:
        """Write one row and commit it (the row survives a SIGKILL once this returns)."""
        if self.f is None:
            raise DatasetError(f"shard {self.path} is closed; a new unit needs a new shard")
        t0 = time.perf_counter()
        n = self.n
        try:
            for c in self.cols:
                ds = self.ds[c.name]
                ds.resize(n + 1, axis=0)
                ds[n] = row[c.name]
            self.write_s += time.perf_counter() - t0
            self.f.attrs[ATTR_WRITE_S] = self.write_s
            self.f.attrs[ATTR_COMPUTE_S] = self.compute_s + compute_s
            self.f.attrs[ATTR_COMMITTED] = n + 1  # the commit point
            self.f.flush()
        except (OSError, RuntimeError) as e:
            raise self._failed(f"write sample {int(row['sample_index'])}", e) from None
        self.n = n + 1
        self.compute_s += compute_s

    def close(self) -> None:
        if self.f is None or not self.f.id.valid:
            return
        try:
            self.f.attrs[ATTR_CLOSED] = True
            self.ds.clear()
            self.f.close()
        except (OSError, RuntimeError) as e:
            raise self._failed("close the shard", e) from None
        self.f = None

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


HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def stored_eof(path: Path) -> int | None:
    """The end-of-file address an HDF5 file's superblock records (versions 0-3), or None.

    Layout from the HDF5 file format specification: version 0/1 superblocks hold the base,
    free-space, end-of-file and driver addresses after 24 (version 1: 28) bytes; version 2/3
    hold base, extension, end-of-file and root addresses after 12 bytes.
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(64)
    except OSError:
        return None
    if len(head) < 16 or head[:8] != HDF5_SIGNATURE:
        return None
    version = head[8]
    if version in (0, 1):
        size, pos = head[13], 24 + (4 if version == 1 else 0)
        slot = 2
    elif version in (2, 3):
        size, pos = head[9], 12
        slot = 2
    else:
        return None
    if size not in (2, 4, 8) or len(head) < pos + (slot + 1) * size:
        return None

    def addr(k: int) -> int:
        return int.from_bytes(head[pos + k * size : pos + (k + 1) * size], "little")

    return addr(0) + addr(slot)


def _pad_cut_shard(path: Path) -> bool:
    """Pad a shard cut short by a failed write to the length its superblock records.

    A write that failed for lack of room (full disk, file-size limit) leaves a superblock
    whose end of file lies past the real end, so HDF5 refuses to open the file; the rows
    committed before the failure lie below the cut. True when the file was padded.

    Raises:
        DatasetError: the padding itself failed (still no room).
    """
    eof = stored_eof(path)
    size = path.stat().st_size
    if eof is None or eof <= size:
        return False
    log.warning("shard %s ends %d bytes before its recorded end (a write failed): padding it "
                "to read back its committed rows", path, eof - size)
    try:
        os.truncate(path, eof)  # extends with zeros (a sparse region on most file systems)
    except OSError as e:
        raise DatasetError(
            f"cannot repair shard {path}: {write_cause(e)}; make room, then {RETRY}"
        ) from None
    try:  # every later scan must read its rows back too: it is no longer cleanly closed
        with h5py.File(path, "r+") as f:
            f.attrs[ATTR_CLOSED] = False
    except OSError:
        return False
    return True


def _locked_elsewhere(path: Path) -> bool:
    """True when another process holds the shard open through HDF5 (which flock()s files)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError as e:
        return e.errno in (errno.EAGAIN, errno.EWOULDBLOCK)
    finally:
        os.close(fd)
    return False


def _open_shard(path: Path, busy_wait_s: float) -> tuple[h5py.File | None, bool]:
    """``path`` opened for reading (None when damaged beyond use: then removed), and whether
    it had to be padded first (its rows must then be read back, closed or not).

    Raises:
        ShardBusyError: another process keeps the shard open for longer than ``busy_wait_s``.
    """
    deadline = time.monotonic() + busy_wait_s
    while True:
        try:
            return h5py.File(path, "r"), False
        except OSError as e:
            if isinstance(e, BlockingIOError) or _locked_elsewhere(path):
                if time.monotonic() < deadline:
                    time.sleep(0.1)
                    continue
                raise ShardBusyError(
                    f"shard {path} is open in another process (an f2f worker whose job was "
                    "killed finishes its sample and exits within seconds; an h5py or HDFView "
                    f"session keeps it until it closes the file); close it, then {RETRY}"
                ) from None
            if _pad_cut_shard(path):
                try:
                    return h5py.File(path, "r"), True
                except OSError as e2:
                    e = e2
            log.warning("shard %s is unreadable (%s): removing it, its samples will be redone",
                        path, e)
            path.unlink(missing_ok=True)
            return None, False


def scan_shard(path: Path, cols: tuple[Column, ...], job_key: str,
               busy_wait_s: float = BUSY_WAIT_S) -> ShardRows | None:
    """The good rows of one shard, or None when the shard cannot be used (it is then removed).

    Raises:
        DatasetError: the shard belongs to another job (different preset/config).
        ShardBusyError: another process has it open (it is being written: never removed).
    """
    f, padded = _open_shard(path, busy_wait_s)
    if f is None:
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
            closed = bool(f.attrs.get(ATTR_CLOSED, False)) and not padded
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
    shard_dir: Path, cols: tuple[Column, ...], job_key: str,
    exclude: Iterable[tuple[Path, int]] = (), busy_wait_s: float = BUSY_WAIT_S,
) -> tuple[dict[int, tuple[Path, int]], list[ShardRows]]:
    """Map every committed sample index to (shard, row) over all shards of ``shard_dir``.

    ``exclude``: (shard, row) pairs known bad (they failed :func:`verify_rows`); another
    copy of the sample, or none, is used instead.
    """
    skip = {(Path(p), int(r)) for p, r in exclude}
    where: dict[int, tuple[Path, int]] = {}
    shards: list[ShardRows] = []
    for path in sorted(Path(shard_dir).glob(SHARD_GLOB)):
        s = scan_shard(path, cols, job_key, busy_wait_s)
        if s is None:
            continue
        shards.append(s)
        for i, r in s.indices.items():
            if (s.path, r) not in skip:
                where.setdefault(i, (s.path, r))
    return where, shards


def next_shard_number(shard_dir: Path) -> int:
    nums = [int(p.stem.split("-")[1]) for p in Path(shard_dir).glob(SHARD_GLOB)
            if p.stem.split("-")[1].isdigit()]
    return max(nums, default=-1) + 1


def shard_path(shard_dir: Path, number: int) -> Path:
    return Path(shard_dir) / f"shard-{number:04d}.h5"


# ---------------------------------------------------------------------------- verification

def fletcher32_ok(chunk: bytes) -> bool:
    """True when a raw chunk's last 4 bytes are HDF5's Fletcher-32 checksum of the rest.

    HDF5's Fletcher-32 filter runs last on write: it sums the filtered (compressed) bytes as
    big-endian 16-bit words (an odd last byte as the high byte of a word), modulo 65535, and
    appends ``sum2 << 16 | sum1`` little-endian. Both sums are compared modulo 65535 (HDF5
    may store 65535 for 0).
    """
    if len(chunk) < 4:
        return False
    body = np.frombuffer(chunk, dtype=np.uint8, count=len(chunk) - 4)
    if body.size % 2:
        body = np.concatenate([body, np.zeros(1, np.uint8)])
    w = body.view(">u2").astype(np.int64)
    s1 = int(w.sum()) % 65535
    s2 = int(np.dot(w, np.arange(w.size, 0, -1, dtype=np.int64))) % 65535
    stored = int.from_bytes(chunk[-4:], "little")
    return s1 == (stored & 0xFFFF) % 65535 and s2 == (stored >> 16) % 65535


def _group(where: Mapping[int, tuple[Path, int]], indices: Iterable[int]
           ) -> dict[Path, list[tuple[int, int]]]:
    by_shard: dict[Path, list[tuple[int, int]]] = {}
    for i in indices:
        p, r = where[i]
        by_shard.setdefault(p, []).append((i, r))
    return by_shard


def verify_rows(where: Mapping[int, tuple[Path, int]], cols: tuple[Column, ...],
                indices: Iterable[int] | None = None) -> dict[int, str]:
    """Sample index -> why its row must not be copied, for the rows the merge would copy.

    Image chunks are checked against their Fletcher-32 checksum without decompressing them
    (a full read where a column has no checksum); small columns are read (h5py verifies
    their checksums), row by row where a block fails. A shard that no longer opens fails
    every row it holds.
    """
    bad: dict[int, str] = {}
    todo = sorted(where) if indices is None else sorted(indices)
    for path, pairs in _group(where, todo).items():
        try:
            f = h5py.File(path, "r")
        except OSError as e:
            for i, r in pairs:
                bad[i] = f"{path.name} row {r} (sample {i}): the shard does not open ({e})"
            continue
        with f:
            g = f[SAMPLES]
            for c in cols:
                ds = g[c.name]
                rows = [r for _, r in pairs]
                if c.kind == "image":
                    zeros = (0,) * (ds.ndim - 1)
                    for i, r in pairs:
                        if i in bad:
                            continue
                        try:
                            raw = ds.id.read_direct_chunk((r, *zeros))[1] if ds.fletcher32 \
                                else b""
                            # all zeros passes Fletcher-32 (a region padded or never written):
                            # then only decoding the chunk tells
                            if raw and raw.count(0) < len(raw) and fletcher32_ok(raw):
                                ok = True
                            else:
                                ds[r]
                                ok = True
                        except (OSError, ValueError, KeyError):
                            ok = False
                        if not ok:
                            bad[i] = (f"{path.name} row {r} (sample {i}): its {c.name} chunk "
                                      "fails its Fletcher-32 checksum")
                    continue
                try:
                    ds[: max(rows) + 1]
                except (OSError, ValueError):
                    for i, r in pairs:
                        try:
                            ds[r]
                        except (OSError, ValueError):
                            bad.setdefault(i, f"{path.name} row {r} (sample {i}): its {c.name} "
                                              "value is unreadable (checksum)")
    return bad


# ---------------------------------------------------------------------------- merge

def _room_needed(by_shard: Mapping[Path, list[tuple[int, int]]]) -> int:
    """Bytes the merged file needs, about: each shard's size times the share of it used."""
    need = 0.0
    for p, pairs in by_shard.items():
        try:
            with h5py.File(p, "r") as f:
                rows = max(1, int(f[SAMPLES]["sample_index"].shape[0]))
        except (OSError, KeyError):
            rows = len(pairs)
        need += p.stat().st_size * min(1.0, len(pairs) / rows)
    return int(need)


def check_room(out: Path, need: int) -> None:
    """Refuse to start a merge the disk holding ``out`` has no room for.

    Raises:
        DatasetError: fewer free bytes than ``need`` (the message gives both).
    """
    st = os.statvfs(out.parent)
    free = st.f_bavail * st.f_frsize
    if need > free:
        raise DatasetError(
            f"cannot merge into {out}: it needs about {need / 1e9:.2f} GB and its disk has "
            f"{free / 1e9:.2f} GB free; the samples are kept in the shards: free space, then "
            f"{RETRY}"
        )


def merge(
    where: Mapping[int, tuple[Path, int]],
    n: int,
    out: Path,
    cols: tuple[Column, ...],
    compression: str,
    attrs: Mapping[str, Any],
    progress: Callable[[int], None] | None = None,
    finish: Callable[[h5py.File], object] | None = None,
) -> float:
    """Write samples ``0..n-1`` from their shards into ``out`` atomically; return seconds.

    ``finish`` gets the merged file, open for writing, before it is closed and renamed (the
    Panda job writes its ``/mask`` split sets there).

    Raises:
        DatasetError: a sample index is missing from the shards, or writing ``out`` failed
            (the message names the cause; the shards are untouched, no ``OUT.tmp`` is left).
    """
    missing = [i for i in range(n) if i not in where]
    if missing:
        raise DatasetError(
            f"cannot merge: {len(missing)} samples missing from the shards (first: "
            f"{missing[:5]}); {RETRY} to produce them"
        )
    t0 = time.perf_counter()
    out = Path(out)
    tmp = out.with_name(out.name + ".tmp")
    tmp.unlink(missing_ok=True)
    by_shard = _group(where, range(n))
    check_room(out, _room_needed(by_shard))
    files = {p: h5py.File(p, "r") for p in by_shard}
    fo: h5py.File | None = None
    try:
        fo = h5py.File(tmp, "w", **NO_CACHE)
        _write_merged(fo, where, n, cols, compression, attrs, files, progress)
        if finish is not None:
            finish(fo)
        fo.close()
        fo = None
        _fsync(tmp)
    except (OSError, RuntimeError) as e:
        _drop(fo)
        tmp.unlink(missing_ok=True)
        raise DatasetError(
            f"cannot write {tmp}: {write_cause(e)}; the samples are kept in the shards: make "
            f"room (free disk space or raise the limit), then {RETRY}"
        ) from None
    finally:
        for f in files.values():
            f.close()
    os.replace(tmp, out)
    _fsync(out.parent)  # the rename itself survives a power loss before the shards go
    return time.perf_counter() - t0


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_merged(fo: h5py.File, where: Mapping[int, tuple[Path, int]], n: int,
                  cols: tuple[Column, ...], compression: str, attrs: Mapping[str, Any],
                  files: Mapping[Path, h5py.File],
                  progress: Callable[[int], None] | None) -> None:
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
        # In blocks of rows (aligned to the chunks), so memory does not grow with n.
        for start in range(0, n, MERGE_BLOCK):
            stop = min(n, start + MERGE_BLOCK)
            block = np.empty((stop - start, *c.shape),
                             dtype=object if c.dtype == "str" else c.dtype)
            for p, pairs in _group(where, range(start, stop)).items():
                src = files[p][SAMPLES][c.name]
                rows = np.asarray([r for _, r in pairs])
                lo, hi = int(rows.min()), int(rows.max()) + 1
                block[np.asarray([i for i, _ in pairs]) - start] = src[lo:hi][rows - lo]
            ds[start:stop] = block
    for done, i in enumerate(range(n)):
        p, r = where[i]
        src_g = files[p][SAMPLES]
        for c in cols:
            if c.kind != "image":
                continue
            zeros = (0,) * len(c.shape)
            mask, chunk = src_g[c.name].id.read_direct_chunk((r, *zeros))
            g[c.name].id.write_direct_chunk((i, *zeros), chunk, mask)
        if progress is not None and (done + 1) % 64 == 0:
            progress(64)
    if progress is not None and n % 64:
        progress(n % 64)
