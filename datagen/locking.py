"""A job's claim on its output: the shards directory, its lock and job manifest, and the
check that an existing ``OUT`` is this job's.

Layout on disk while a job runs (``OUT`` is the requested file)::

    OUT.shards/job.json        the job identity; a rerun with another identity is refused
    OUT.shards/.lock           flock'ed by the running job (two jobs cannot share OUT)
    OUT.shards/shard-XXXX.h5   rows of one unit of sample indices, committed row by row

Nothing under ``OUT.shards/`` (nor ``OUT`` itself) is deleted by a job that does not hold
the lock: ``--overwrite`` takes it first, like any writer, and a job removes its directory
before it lets the lock go.
"""

from __future__ import annotations

import fcntl
import json
import logging
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import h5py

from datagen import layout
from datagen.errors import DatasetError
from datagen.writer import ATTR_COMMITTED, SHARD_GLOB

log = logging.getLogger(__name__)

MANIFEST = "job.json"
LOCK = ".lock"


def shards_dir(out: Path) -> Path:
    return out.with_name(out.name + ".shards")


def fix_hint() -> str:
    return "rerun with --overwrite to replace it, or choose another --out"


def check_existing_output(out: Path, key_json: str) -> bool:
    """True when ``out`` already holds this job's complete dataset."""
    if not out.exists():
        return False
    try:
        with h5py.File(out, "r") as f:
            key = str(f.attrs.get(layout.ATTR_JOB_KEY, ""))
    except OSError as e:
        raise DatasetError(
            f"{out} exists but is not a readable f2f dataset ({e}); {fix_hint()}"
        ) from None
    if key != key_json:
        raise DatasetError(
            f"{out} already holds a different dataset (preset, seed, n or config differ); "
            f"{fix_hint()}"
        )
    return True


def busy(directory: Path) -> DatasetError:
    """The refusal every second writer gets (with or without ``--overwrite``)."""
    return DatasetError(
        f"another f2f generate is writing into {directory}; wait for it, or use another --out"
    )


@contextmanager
def locked(directory: Path) -> Iterator[None]:
    """Hold the job's lock (``flock`` on ``directory/.lock``, created if needed) for the block.

    The lock file is checked after locking: a job that finished removed its directory, lock
    file included, while this one waited for it, and a lock on that removed file would
    protect nothing.

    Raises:
        DatasetError: another job holds the lock (:func:`busy`).
    """
    while True:
        directory.mkdir(parents=True, exist_ok=True)
        path = directory / LOCK
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise busy(directory) from None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # locked a file that was removed meanwhile: lock the directory's new one
    try:
        yield
    finally:
        os.close(fd)


def committed_rows(directory: Path) -> int:
    """Rows committed in the shards of ``directory`` (a shard that does not open counts 0)."""
    total = 0
    for p in directory.glob(SHARD_GLOB):
        try:
            with h5py.File(p, "r") as f:
                total += int(f.attrs.get(ATTR_COMMITTED, 0))
        except OSError:
            continue
    return total


def clear(directory: Path, keep_lock: bool = True) -> None:
    """Remove the shards and the manifest (and the lock file unless ``keep_lock``); call it
    with the lock held."""
    for p in directory.iterdir():
        if keep_lock and p.name == LOCK:
            continue
        if p.is_dir():
            shutil.rmtree(p)
        else:
            p.unlink(missing_ok=True)


def check_manifest(directory: Path, key_json: str) -> None:
    """Write the job's manifest, or refuse the unfinished shards of another job.

    A failed first attempt that saved nothing (it stopped at its first sample) does not
    block the corrected command: its manifest and empty shards are replaced.

    Raises:
        DatasetError: ``directory`` holds committed rows of another job.
    """
    path = directory / MANIFEST
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            old = None
        if old == json.loads(key_json):
            return
        if committed_rows(directory) > 0:
            raise DatasetError(
                f"{directory} holds the unfinished shards of a different job (preset, seed, n "
                f"or config differ from this command); {fix_hint()}"
            )
        log.info("%s: replacing an earlier attempt that saved no samples", directory)
        clear(directory)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(key_json)
    os.replace(tmp, path)
