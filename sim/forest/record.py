"""What a flight records: one :class:`FrameRecord` per logged frame and the
:class:`FlightStats` totals.

The records hold simulator values as they are (floats unrounded, ``None`` where a field does
not apply); how they are written to a file (``frames.csv``: column order, rounding, empty
cells) is the writer's, :func:`datagen.forest.frame_row`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar, Literal, NamedTuple

from sim.forest.depth_quality import DepthQuality
from sim.forest.failure import FailureLabel
from sim.forest.navigation import TrajectoryLabel

Mode = Literal["fly", "maneuver"]

# How a text table or log line writes a label-derived rate that was not measured (the label
# was off, or no frame was labelled): JSON carries None (null), never 0, which reads as
# "perception never failed".
NOT_MEASURED = "n/a (labels off)"


def rate_text(rate: float | None, spec: str = ".2f") -> str:
    """``rate`` formatted with ``spec``; :data:`NOT_MEASURED` for None."""
    return NOT_MEASURED if rate is None else format(rate, spec)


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
    event: str = ""  # "", "failure", "crash", "too_close", "stuck"
    traj: TrajectoryLabel | None = None  # the paper's label (flight frames)
    quality: DepthQuality | None = None  # the planner's depth in its band


@dataclass
class FlightStats:
    frames: int = 0
    flight_frames: int = 0
    failed_frames: int = 0
    # flown in flight mode inside the forest (flight.edge_margin inside the trees' band),
    # what distance between interventions counts [m]
    distance: float = 0.0
    outside_distance: float = 0.0  # flown in flight mode beyond that band [m]
    maneuvers: int = 0
    recovered: int = 0
    interventions: int = 0
    crashes: int = 0
    too_close: int = 0
    failed_recoveries: int = 0  # interventions from successive failed recoveries
    stuck: int = 0  # interventions for no progress (flight.stall_s)
    # the depth-quality label ran (failure.depth_label): without it failure_rate is not
    # measured (None in as_dict), not 0
    depth_labelled: bool = True
    traj_frames: int = 0  # flight frames with the paper's trajectory label
    traj_failed_frames: int = 0  # ... where perception mislabelled the trajectories
    wall_s: float = 0.0
    render_ms: float = 0.0  # mean
    perception_ms: float = 0.0  # mean: the depth source (and the sparse estimator)
    # sums over flight frames; means per flight frame after per_frame() (datagen.forest.fly,
    # bench forest):
    observe_ms: float = 0.0  # render + image + perception + map fusion + labels
    plan_ms: float = 0.0  # obstacle window, clearance field, 78 primitives (x2 with the
    # trajectory label)
    physics_ms: float = 0.0  # 25 physics steps with the controller
    # the same stages in the process's CPU time (llvmpipe's render threads included), means
    # per flight frame like the wall-clock ones: on a shared machine these compare
    render_cpu_ms: float = 0.0
    perception_cpu_ms: float = 0.0
    observe_cpu_ms: float = 0.0
    plan_cpu_ms: float = 0.0
    physics_cpu_ms: float = 0.0

    # the stage timings ForestFlight sums per frame and per_frame() turns into means
    TIMINGS: ClassVar[tuple[str, ...]] = (
        "render_ms", "perception_ms", "observe_ms", "plan_ms", "physics_ms",
        "render_cpu_ms", "perception_cpu_ms", "observe_cpu_ms", "plan_cpu_ms",
        "physics_cpu_ms")

    def per_frame(self) -> None:
        """Turn the summed stage timings (:data:`TIMINGS`) into means per flight frame."""
        n = max(self.flight_frames, 1)
        for k in self.TIMINGS:
            setattr(self, k, getattr(self, k) / n)

    @property
    def distance_flown(self) -> float:
        """Both, inside and beyond the band (throughput: km per hour) [m]."""
        return self.distance + self.outside_distance

    def as_dict(self) -> dict[str, float | None]:
        d = dataclasses.asdict(self)
        d["distance_flown"] = self.distance_flown
        # this run alone: distance / interventions, inf without one (a censored run; pool
        # runs with sim.forest.metrics.distance_between_interventions)
        d["distance_between_interventions"] = (
            self.distance / self.interventions if self.interventions else float("inf")
        )
        # None: not measured (that label was off, or no frame was labelled), never 0
        d["trajectory_failure_rate"] = (self.traj_failed_frames / self.traj_frames
                                        if self.traj_frames else None)
        d["failure_rate"] = (self.failed_frames / max(self.frames, 1)
                             if self.depth_labelled else None)
        # maneuvers trigger on the depth-quality label and a recovery is judged by it: with
        # that label off no maneuver flies and the rate is not measured either
        d["recovery_rate"] = (self.recovered / max(self.maneuvers, 1)
                              if self.depth_labelled else None)
        return d
