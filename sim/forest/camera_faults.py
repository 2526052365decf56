"""Camera faults from ``faults/`` applied to the forest camera stream.

Uses ``faults.FaultSchedule`` when the family needs stream state (e.g. frozen frames) and
``faults.apply(image, name, rng=rng, **faults.params_for(name, severity))`` otherwise.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from sim.errors import InvalidNameError
from sim.forest.config import FaultConfig


def available() -> list[str]:
    """Fault families ``faults/`` provides ([] until it is installed)."""
    try:
        import faults

        return list(faults.names())
    except (ImportError, AttributeError):
        return []


class FaultStream:
    """Applies one configured fault to every frame (a no-op when ``name`` is empty)."""

    def __init__(self, cfg: FaultConfig) -> None:
        self.cfg = cfg
        self.params: dict[str, Any] = {}
        self.state: Any = None
        if not cfg.name:
            return
        names = available()
        if cfg.name not in names:
            raise InvalidNameError(
                f"unknown camera fault {cfg.name!r}; faults.names() gives {names} "
                "(empty: the faults package is not available yet)"
            )
        import faults

        self.params = dict(faults.params_for(cfg.name, cfg.severity))

    def __call__(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if not self.cfg.name:
            return image
        import faults

        out = faults.apply(image, self.cfg.name, rng=rng, **self.params)
        return np.asarray(out, dtype=np.uint8)

    def get_state(self) -> Any:
        return copy.deepcopy(self.state)

    def set_state(self, s: Any) -> None:
        self.state = copy.deepcopy(s)
