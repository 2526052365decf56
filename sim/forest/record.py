"""What a flight records: one :class:`FrameRecord` per logged frame and the
:class:`FlightStats` totals.

The records hold simulator values as they are (floats unrounded, ``None`` where a field does
not apply); how they are written to a file (``frames.csv``: column order, rounding, empty
cells) is the writer's, :func:`datagen.forest.frame_row`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal, NamedTuple

from sim.forest.failure import FailureLabel

Mode = Literal["fly", "maneuver"]


class FrameRecord(NamedTuple):
    frame: int  # frame counter of the flight
    t: float  # physics time [s]
    x: float  # body position [m]
    y: float
    z: float
    yaw: float  # [rad]
    label: FailureLabel  # this frame's perception label (a probe's, in a maneuver)
    render_ms: float
    perception_ms: float
    mode: Mode
    failed: bool  # the failure flag the flight acts on (with hold_frames; a probe's label)
    primitive: int = -1  # the planner's choice (-1: none)
    p_collision: float | None = None  # the chosen primitive's collision probability
    maneuver: str = ""  # the maneuver flown (mode "maneuver")
    event: str = ""  # "", "failure", "crash", "too_close"


@dataclass
class FlightStats:
    frames: int = 0
    flight_frames: int = 0
    failed_frames: int = 0
    distance: float = 0.0  # flown in flight mode [m]
    maneuvers: int = 0
    recovered: int = 0
    interventions: int = 0
    crashes: int = 0
    too_close: int = 0
    failed_recoveries: int = 0  # interventions from successive failed recoveries
    wall_s: float = 0.0
    render_ms: float = 0.0  # mean
    perception_ms: float = 0.0  # mean

    def as_dict(self) -> dict[str, float]:
        d = dataclasses.asdict(self)
        d["distance_per_intervention"] = self.distance / max(self.interventions, 1)
        d["failure_rate"] = self.failed_frames / max(self.frames, 1)
        d["recovery_rate"] = self.recovered / max(self.maneuvers, 1)
        return d
