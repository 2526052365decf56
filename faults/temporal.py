"""Temporal faults: frozen frame and dropped frame.

On one isolated frame a frozen frame is the frame itself (nothing to repeat); its stream
behaviour, holding the frame at onset while the fault lasts as the paper's code did, lives in
:class:`faults.schedule.FaultSchedule`, which keeps the held frame. A dropped frame is black.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from faults.base import FaultSpec, Param, register

FROZEN_FRAME = "frozen_frame"
DROPPED_FRAME = "dropped_frame"


def frozen_frame(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                 ) -> np.ndarray:
    return image.copy()  # the schedule substitutes the held frame


register(FaultSpec(
    name=FROZEN_FRAME,
    family="temporal",
    fn=frozen_frame,
    summary="frozen frame: the stream repeats one frame while the fault lasts (via "
            "FaultSchedule); identity on a single frame",
    params=(
        Param("hold", "str", "onset", "'onset': hold the first frame of each active run (the "
              "paper); 'previous': repeat the last frame shown before the run",
              choices=("onset", "previous")),
    ),
    severity=tuple({"hold": "onset"} for _ in range(5)),  # no gradation: duration is the dose
    random=False,
    stateful=True,
    identity_on_single_frame=True,
))


def dropped_frame(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                  ) -> np.ndarray:
    return np.full_like(image, int(p["value"]))


register(FaultSpec(
    name=DROPPED_FRAME,
    family="temporal",
    fn=dropped_frame,
    summary="dropped frame: the frame is replaced by a constant (black by default)",
    params=(
        Param("value", "int", 0, "value of every channel of the dropped frame", low=0, high=255),
    ),
    severity=tuple({"value": 0} for _ in range(5)),  # no gradation: how often is the dose
    random=False,
))
