"""Camera faults from ``faults/`` scheduled on the forest camera stream.

One :class:`faults.FaultEvent` of the configured family, with the parameters
``faults.params_for(name, severity)``, acts on every frame through a
:class:`faults.FaultSchedule` (which keeps the stream state that frozen frames need and
draws its randomness from its seed and the frame time, so a branch replays exactly).
Severities in ``faults/`` are defined for 640-pixel-wide frames; pixel-sized parameters
(blur kernels and radii, motion lengths, occlusion radii) are scaled to the camera width,
as docs/faults.md prescribes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.errors import InvalidNameError
from sim.forest.config import FaultConfig


def available() -> list[str]:
    """Fault families ``faults/`` provides ([] when it cannot be imported)."""
    try:
        import faults

        return list(faults.names())
    except (ImportError, AttributeError):
        return []


def scale_pixel_params(name: str, params: dict[str, Any], scale: float) -> dict[str, Any]:
    """Scale the pixel-sized parameters of a fault defined for 640-wide frames."""
    keys: tuple[str, ...] = ("k", "sigma", "radius", "length") if "blur" in name else ()
    if name == "lens_occlusion":
        keys = ("radius",)
    out = dict(params)
    for k in keys:
        v = out.get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        out[k] = max(1, int(round(v * scale))) if isinstance(v, int) else float(v) * scale
    return out


class FaultStream:
    """Applies the configured fault to each frame (a no-op when ``name`` is empty)."""

    def __init__(self, cfg: FaultConfig, seed: int = 0, width: int = 640) -> None:
        self.cfg = cfg
        self.schedule: Any = None
        if not cfg.name:
            return
        names = available()
        if cfg.name not in names:
            raise InvalidNameError(
                f"unknown camera fault {cfg.name!r}; faults.names() gives {names}"
            )
        import faults

        params = scale_pixel_params(cfg.name, dict(faults.params_for(cfg.name, cfg.severity)),
                                    width / 640.0)
        event = faults.FaultEvent(fault=cfg.name, params=params)
        self.schedule = faults.FaultSchedule([event], seed=seed)

    def __call__(self, image: np.ndarray, t: float) -> np.ndarray:
        """The faulty frame at stream time ``t`` [s]."""
        if self.schedule is None:
            return image
        return np.asarray(self.schedule(image, t), dtype=np.uint8)

    def get_state(self) -> Any:
        return None if self.schedule is None else self.schedule.get_state()

    def set_state(self, s: Any) -> None:
        if self.schedule is not None and s is not None:
            self.schedule.set_state(s)
