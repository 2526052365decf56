"""Checks of the paths a command will write or read, made before any work starts.

Pure standard library (like :mod:`f2f.errors`), so every layer's command line and library
entry points can check their paths the same way. Each check raises
:class:`f2f.errors.InvalidParameterError` with a one-line message that names the option
and the fix; none of them creates anything.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from f2f.errors import InvalidParameterError

# Kernel interfaces, not storage: nothing f2f writes belongs there.
VIRTUAL_ROOTS = ("/proc", "/sys", "/dev")


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _virtual_root(path: Path) -> str | None:
    resolved = str(path.resolve())
    for root in VIRTUAL_ROOTS:
        if resolved == root or resolved.startswith(root + "/"):
            return root
    return None


def _can_create_in(directory: Path) -> OSError | None:
    """None when a file can be created in ``directory`` (tried with a temporary file)."""
    try:
        fd, name = tempfile.mkstemp(prefix=".f2f-write-check-", dir=directory)
    except OSError as e:
        return e
    os.close(fd)
    os.unlink(name)
    return None


def _check_parent(path: Path, flag: str, parent_must_exist: bool = False) -> None:
    parent = path.parent if str(path.parent) else Path(".")
    if parent_must_exist and not parent.exists():
        raise InvalidParameterError(
            f"{flag} {path}: directory {parent} does not exist; create it (mkdir -p {parent}) "
            "or choose another path"
        )
    base = _nearest_existing(parent)
    if not base.is_dir():
        raise InvalidParameterError(
            f"{flag} {path}: {base} is not a directory; choose a path inside a directory"
        )
    err = _can_create_in(base)
    if err is not None:
        raise InvalidParameterError(
            f"{flag} {path}: cannot create files in {base} ({err.strerror or err}); choose a "
            "writable location"
        )


def output_file(value: str | os.PathLike[str], flag: str = "--out",
                suffixes: tuple[str, ...] = (), parent_must_exist: bool = False) -> Path:
    """``value`` as the path of a file to create or replace; raise naming ``flag``.

    Refused: an empty value, a directory (``/`` included), a path under ``/proc``, ``/sys``
    or ``/dev``, a parent that is a file, a location where no file can be created, (when
    ``suffixes`` is given) any other file extension, and (``parent_must_exist``) a missing
    directory; otherwise missing directories are the caller's to create.
    """
    text = os.fspath(value)
    if not text.strip():
        raise InvalidParameterError(f"{flag} is empty; name a file, e.g. {flag} data/out.h5")
    path = Path(text)
    root = _virtual_root(path)
    if root is not None:
        raise InvalidParameterError(
            f"{flag} {path} is under {root}, a kernel interface, not storage; choose a path "
            "on a disk"
        )
    if path.is_dir():
        raise InvalidParameterError(
            f"{flag} {path} is a directory; name a file inside it, e.g. "
            f"{flag} {path / ('out' + (suffixes[0] if suffixes else '.h5'))}"
        )
    if suffixes and path.suffix.lower() not in suffixes:
        raise InvalidParameterError(
            f"{flag} {path}: expected a file ending in {' or '.join(suffixes)}"
        )
    _check_parent(path, flag, parent_must_exist)
    return path


def output_dir(value: str | os.PathLike[str], flag: str = "--out") -> Path:
    """``value`` as a directory to create or write into; raise naming ``flag``."""
    text = os.fspath(value)
    if not text.strip():
        raise InvalidParameterError(f"{flag} is empty; name a directory, e.g. {flag} runs/x")
    path = Path(text)
    root = _virtual_root(path)
    if root is not None:
        raise InvalidParameterError(
            f"{flag} {path} is under {root}, a kernel interface, not storage; choose a "
            "directory on a disk"
        )
    if path.exists() and not path.is_dir():
        raise InvalidParameterError(
            f"{flag} {path} is an existing file; a run directory is needed: remove the file "
            "or choose another name"
        )
    if path.is_dir():
        err = _can_create_in(path)
        if err is not None:
            raise InvalidParameterError(
                f"{flag} {path}: cannot create files in it ({err.strerror or err}); choose a "
                "writable directory"
            )
        return path
    _check_parent(path, flag)
    return path


def input_file(value: str | os.PathLike[str], flag: str) -> Path:
    """``value`` as an existing, readable regular file; raise naming ``flag``."""
    text = os.fspath(value)
    if not text.strip():
        raise InvalidParameterError(f"{flag} is empty; name an existing file")
    path = Path(text)
    if not path.exists():
        raise InvalidParameterError(f"{flag} {path} does not exist")
    if path.is_dir():
        raise InvalidParameterError(f"{flag} {path} is a directory; name a file")
    if not os.access(path, os.R_OK):
        raise InvalidParameterError(f"{flag} {path} is not readable (permissions)")
    return path
