"""The simulators' exceptions. Every message names the fix.

The generic kinds (:class:`F2FError`, :class:`InvalidParameterError`,
:class:`InvalidNameError`) come from the root kernel :mod:`f2f.errors` and are re-exported
here for the simulators' callers; the errors below are the simulators' own.
"""

from __future__ import annotations

from f2f.errors import F2FError, InvalidNameError, InvalidParameterError

__all__ = [
    "F2FError",
    "InvalidNameError",
    "InvalidParameterError",
    "PlanningError",
    "PlanningTimeoutError",
    "RenderBackendError",
]


class RenderBackendError(F2FError, RuntimeError):
    """No OpenGL backend could be loaded for headless rendering."""


class PlanningError(F2FError, RuntimeError):
    """A planner was misconfigured or could not reach a verdict (a planner that finds no path
    within its budget is an outcome, not this)."""


class PlanningTimeoutError(PlanningError):
    """A motion-planning solve ran out of wall-clock time (its safety net) before its
    deterministic check budget: the machine, not the seed, would have decided its outcome."""
