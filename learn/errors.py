"""The learning layer's exceptions. Every message names the fix."""

from __future__ import annotations

from f2f.errors import F2FError


class CheckpointError(F2FError, OSError):
    """A model checkpoint is missing, corrupt or incompatible."""
