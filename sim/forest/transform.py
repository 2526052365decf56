"""The seam through which a caller's camera fault reaches the forest camera stream.

``sim`` does not build faults (they live downstream, in ``faults``): as
``PandaSim.run(seed, image_transform)`` takes an image transform, :class:`ForestFlight`
takes a :class:`FrameTransform`, a stateful function of (frame, stream time) whose state is
saved and restored with the flight's, so a branch replays bit-exactly.
``faults.camera_schedule(name, severity, seed, width)`` (a ``faults.FaultSchedule``) is one.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np


class FrameTransform(Protocol):
    """What the flight applies to each camera frame after the illumination model."""

    def __call__(self, frame: np.ndarray, t: float) -> np.ndarray:
        """The transformed frame at stream time ``t`` [s] (``frame`` is not modified)."""
        ...

    def get_state(self) -> Any:
        """A copy of the stream state, for :meth:`ForestFlight.snapshot`."""
        ...

    def set_state(self, state: Any) -> None:
        """Restore a state from :meth:`get_state`."""
        ...
