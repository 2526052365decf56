"""The project's exceptions. Every message names the fix.

All f2f errors derive from :class:`F2FError`, so a caller (or the CLI) can catch one type.
"""

from __future__ import annotations


class F2FError(Exception):
    """Base class of every error raised by f2f on purpose."""


class InvalidParameterError(F2FError, ValueError):
    """A parameter is out of its valid range or of the wrong type."""


class InvalidNameError(F2FError, KeyError):
    """An unknown name (scene, fault, model, body, preset...); the message lists the valid ones."""

    def __str__(self) -> str:  # KeyError quotes its message; show it plainly.
        return str(self.args[0]) if self.args else ""


class RenderBackendError(F2FError, RuntimeError):
    """No OpenGL backend could be loaded for headless rendering."""


class PlanningError(F2FError, RuntimeError):
    """A planner was misconfigured (a planner that finds no path is an outcome, not this)."""


class DatasetError(F2FError, OSError):
    """A dataset file is missing, truncated, corrupt or has the wrong schema."""


class CheckpointError(F2FError, OSError):
    """A model checkpoint is missing, corrupt or incompatible."""
