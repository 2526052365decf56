"""The project's root exception and the generic kinds of mistake. Every message names the fix.

All f2f errors derive from :class:`F2FError`, so a caller (or the CLI) can catch one type.
Errors specific to one layer live in that layer (``sim.errors``, ``faults.errors``,
``datagen.errors``, ``learn.errors``). This module imports nothing.
"""

from __future__ import annotations


class F2FError(Exception):
    """Base class of every error raised by f2f on purpose."""


class InvalidParameterError(F2FError, ValueError):
    """A parameter is out of its valid range or of the wrong type."""


class InvalidNameError(InvalidParameterError, KeyError):
    """An unknown name (scene, fault, model, body, preset...); the message lists the valid ones.

    A name is a parameter too: ``except InvalidParameterError`` also catches an unknown name,
    so each kind of mistake raises one type wherever it is made."""

    def __str__(self) -> str:  # KeyError quotes its message; show it plainly.
        return str(self.args[0]) if self.args else ""
