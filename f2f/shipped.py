"""Files carried to a worker by value, so worker processes and Ray nodes need no shared file
system.

A job that needs a model file holds a :class:`ShippedFile` (its name, SHA-256 and bytes)
instead of its path; the worker writes it once into its own temporary directory, under its
hash, and reads it there by path with the loader it always used::

    f = ShippedFile.of("models/introspection.pt")        # in the driver
    net = Introspector.load(f.local_path())                # in the worker, any node

The bytes travel with the pickled job (a spawned pool's pipe, Ray's object store), a few MB
per model.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from f2f.errors import F2FError


class ShippedFileError(F2FError, OSError):
    """A shipped file could not be read in the driver or written in the worker."""


@dataclass(frozen=True)
class ShippedFile:
    name: str  # the file's name where it was read (kept, so messages name it)
    sha256: str  # of ``data``
    data: bytes = field(repr=False)

    @staticmethod
    def of(path: str | os.PathLike[str]) -> ShippedFile:
        p = Path(path)
        try:
            data = p.read_bytes()
        except OSError as e:
            raise ShippedFileError(f"cannot read {str(p)!r} to send it to the workers "
                                   f"({e.strerror or e}); check the path") from None
        return ShippedFile(p.name, hashlib.sha256(data).hexdigest(), data)

    def local_path(self, directory: str | os.PathLike[str] | None = None) -> Path:
        """The file written in ``directory`` (default: this machine's temporary directory,
        ``f2f-shipped/``) as ``<sha256 prefix>-<name>``; written once per machine, atomically,
        and reused while its bytes match."""
        d = Path(directory) if directory is not None else (
            Path(tempfile.gettempdir()) / "f2f-shipped")
        p = d / f"{self.sha256[:16]}-{self.name}"
        try:
            if p.is_file() and p.stat().st_size == len(self.data) and \
                    hashlib.sha256(p.read_bytes()).hexdigest() == self.sha256:
                return p
            d.mkdir(parents=True, exist_ok=True)
            tmp = p.with_name(f"{p.name}.{os.getpid()}.tmp")
            tmp.write_bytes(self.data)
            os.replace(tmp, p)
        except OSError as e:
            raise ShippedFileError(f"cannot write {self.name!r} into {str(d)!r} on this worker "
                                   f"({e.strerror or e}); free space there or set TMPDIR") from None
        return p
