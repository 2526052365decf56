"""The fault library's exceptions. Every message names the fix.

The generic kinds come from the root kernel :mod:`f2f.errors` (re-exported here);
``faults`` imports nothing else of f2f.
"""

from __future__ import annotations

from f2f.errors import F2FError, InvalidNameError, InvalidParameterError

__all__ = ["CodecError", "F2FError", "FaultPluginError", "InvalidNameError",
           "InvalidParameterError"]


class CodecError(F2FError, RuntimeError):
    """An image codec the fault needs failed (e.g. OpenCV built without JPEG)."""


class FaultPluginError(F2FError, RuntimeError):
    """A fault plugin (an ``f2f.faults`` entry point) does not load or is not a FaultSpec."""
