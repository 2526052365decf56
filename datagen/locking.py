"""A job's claim on its output: the shards directory, its lock and job manifest, and the
check that an existing ``OUT`` is this job's.

Layout on disk while a job runs (``OUT`` is the requested file)::

    OUT.shards/job.json        the job identity; a rerun with another identity is refused
    OUT.shards/.lock           flock'ed by the running job (two jobs cannot share OUT)
    OUT.shards/shard-XXXX.h5   rows of one unit of sample indices, committed row by row
"""

from __future__ import annotations

import fcntl
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import h5py

from datagen import layout
from datagen.errors import DatasetError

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


@contextmanager
def locked(directory: Path) -> Iterator[None]:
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


def check_manifest(directory: Path, key_json: str) -> None:
    path = directory / MANIFEST
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            old = None
        if old != json.loads(key_json):
            raise DatasetError(
                f"{directory} holds the unfinished shards of a different job (preset, seed, n "
                f"or config differ from this command); {fix_hint()}"
            )
        return
    tmp = path.with_suffix(".tmp")
    tmp.write_text(key_json)
    os.replace(tmp, path)
