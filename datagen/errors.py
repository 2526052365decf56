"""The dataset layer's exceptions. Every message names the fix."""

from __future__ import annotations

from f2f.errors import F2FError


class DatasetError(F2FError, OSError):
    """A dataset file is missing, truncated, corrupt or has the wrong schema."""
