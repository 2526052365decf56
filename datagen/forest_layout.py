"""The HDF5 layout of the forest datasets, declared once: column names, per-sample shapes
and dtypes, the labels and the collectors' configs that set the shapes. The collectors
(:mod:`datagen.forest_frames`, :mod:`datagen.forest_failures`) write with it, ``f2f
validate`` checks with it, and ``learn`` reads the files by these names.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Final, Literal

from datagen.layout import Column
from sim.config import Checked, ConfigValueError, Range, at_least, between, positive
from sim.forest.config import SimConfig
from sim.forest.constants import MANEUVERS
from sim.forest.map_features import MAP_FEATURE_DIM

# Ground-truth failure labels stored per frame, in this order.
LABELS: tuple[str, ...] = ("depth",)
RECOVERY_LABEL: Final = 0  # column of LABELS whose "ok" at a probe is a recovery

# Recorded flights (preset introspection).
IMAGES: Final = "images"
LABELS_COL: Final = "labels"
SEGMENT: Final = "segment"
FLYING: Final = "flying"
FAMILY: Final = "family"
SITUATION: Final = "situation"
DISTANCE: Final = "distance"
INTERVENTIONS: Final = "interventions"
SEED: Final = "seed"
SAMPLE_INDEX: Final = "sample_index"
TIME_SAMPLE: Final = "time_sample"
# Failures (presets failures, failures_gt).
HAS_FAILURE: Final = "has_failure"
FAILURE_SCORE: Final = "failure_score"
TRIGGER_IMAGES: Final = "trigger_images"
TRIGGER_VALID: Final = "trigger_valid"
TRIGGER_SCORES: Final = "trigger_scores"
TRIGGER_LABELS: Final = "trigger_labels"
TRIGGER_FEATURES: Final = "trigger_features"
TRIGGER_RESPONSE: Final = "trigger_response_features"
MANEUVER_IMAGES: Final = "maneuver_images"
MANEUVER_VALID: Final = "maneuver_valid"
MANEUVER_LABELS: Final = "maneuver_labels"
MANEUVER_FEATURES: Final = "maneuver_features"
MANEUVER_KEPT: Final = "maneuver_kept"
MANEUVER_EPSILON: Final = "maneuver_epsilon"
RECOVERED: Final = "recovered"
RECOVERY_PROBE: Final = "recovery_probe"
CRASHED: Final = "crashed"
EXECUTED: Final = "executed"
START_X: Final = "start_x"
FLIGHT_S: Final = "flight_s"
TRIGGER_POSE: Final = "trigger_xyz_yaw"
# the vehicle's obstacle-map features at the alert (sim.forest.map_features; optional:
# files collected before 2026-12-25 lack it)
TRIGGER_MAP: Final = "trigger_map_features"


@dataclass(frozen=True)
class FramesConfig(Checked):
    RANGES: ClassVar[dict[str, Range]] = {
        "seconds": positive("s"), "height": at_least(1, "px"), "width": at_least(1, "px")}

    seconds: float = 20.0  # simulated flight per sample [s]
    height: int = 60  # thumbnail [px]
    width: int = 80
    mixture: str = "introspection"  # datagen.forest_conditions.MIXTURES key
    # where low light and low texture hold: "flight" (everywhere) or "stands"
    # (datagen.forest_conditions.draw)
    situations: Literal["flight", "stands"] = "flight"

    def frames(self, fps: float) -> int:
        return int(round(self.seconds * fps))


def frames_columns(fc: FramesConfig, fps: float) -> tuple[Column, ...]:
    n, L = fc.frames(fps), len(LABELS)
    return (
        Column(IMAGES, (n, fc.height, fc.width, 3), "uint8", "image",
               "camera frames (after illumination and fault) as thumbnails, in time order"),
        Column(LABELS_COL, (n, L), "int8", "array",
               f"ground-truth perception failure per frame, columns {list(LABELS)}"),
        Column(SEGMENT, (n,), "int16", "array",
               "flight segment of each frame (a new one after every intervention)"),
        Column(FLYING, (n,), "bool", "array", "frame flown in flight mode"),
        Column(FAMILY, (), "str", "str", "situation family (condition) of the flight"),
        Column(SITUATION, (), "str", "str", "the situation's drawn parameters (JSON)"),
        Column(DISTANCE, (), "float32", "scalar", "distance flown [m]"),
        Column(INTERVENTIONS, (), "int32", "scalar", "interventions during the flight"),
        Column(SEED, (), "int64", "scalar", "the sample's seed: forest, situation, flight"),
        Column(SAMPLE_INDEX, (), "int64", "scalar", "index i of the sample in its job"),
        Column(TIME_SAMPLE, (), "float64", "scalar", "wall seconds to produce the sample",
               deterministic=False),
    )


@dataclass(frozen=True)
class FailuresConfig(Checked):
    RANGES: ClassVar[dict[str, Range]] = {
        "height": at_least(1, "px"), "width": at_least(1, "px"), "window": at_least(1),
        "max_seconds": positive("s"), "route": positive("m"),
        "keep": between(0.0, 1.0, low_open=True)}

    height: int = 60  # thumbnail [px]
    width: int = 80
    window: int = 8  # frames stored up to and including the trigger frame
    max_seconds: float = 40.0  # give up looking for a failure after this much flight [s]
    delay: tuple[float, float] = (1.0, 4.0)  # eligible after warm-up + =U(lo, hi) s of flight
    route: float = 150.0  # forest length flown along [m]
    keep: float = 0.1  # L1 thinning ratio (Eq. 1)
    mixture: str = "failures"
    situations: Literal["flight", "stands"] = "flight"  # as FramesConfig.situations

    def check(self) -> None:
        if len(self.delay) != 2 or self.delay[0] > self.delay[1]:
            raise ConfigValueError("delay", self.delay, "(lo, hi) with 0 <= lo <= hi s",
                                   owner=type(self).__name__)


def probes_per_maneuver(cfg: SimConfig) -> int:
    """Probe frames in a full maneuver (from the end of the first hover to the end)."""
    mc = cfg.maneuver
    dt = 1.0 / cfg.camera.fps
    n = int(round((mc.hover_before + mc.duration + mc.hover_after) / dt))
    first = int(round(mc.hover_before / dt))
    return len(range(first, n, mc.probe_every))


def failure_columns(fc: FailuresConfig, cfg: SimConfig, feature_dim: int,
                    response_dim: int) -> tuple[Column, ...]:
    P, W, L, A = probes_per_maneuver(cfg), fc.window, len(LABELS), len(MANEUVERS)
    img = (fc.height, fc.width, 3)
    return (
        Column(HAS_FAILURE, (), "bool", "scalar", "the detector raised an alarm"),
        Column(FAILURE_SCORE, (), "float32", "scalar", "detector score at the trigger"),
        Column(TRIGGER_IMAGES, (W, *img), "uint8", "image",
               "the last frames up to the trigger frame (last row), oldest first"),
        Column(TRIGGER_VALID, (W,), "bool", "array", "row holds a frame of this segment"),
        Column(TRIGGER_SCORES, (W,), "float32", "array", "detector score of each frame"),
        Column(TRIGGER_LABELS, (W, L), "int8", "array",
               f"ground-truth failure labels {list(LABELS)} of each frame"),
        Column(TRIGGER_FEATURES, (W, feature_dim), "float16", "array",
               "detector features of each frame (online, with motion history)"),
        Column(TRIGGER_RESPONSE, (response_dim,), "float32", "array",
               "the trigger frame's response features (spatial fc7)"),
        Column(MANEUVER_IMAGES, (A, P, *img), "uint8", "image",
               f"probe frames of each maneuver {list(MANEUVERS)}, until recovery or end"),
        Column(MANEUVER_VALID, (A, P), "bool", "array", "probe row recorded"),
        Column(MANEUVER_LABELS, (A, P, L), "int8", "array",
               "ground-truth labels of each probe (the recovery judgement)"),
        Column(MANEUVER_FEATURES, (A, P, response_dim), "float16", "array",
               "response features (spatial fc7) of each probe frame"),
        Column(MANEUVER_KEPT, (A, P), "bool", "array",
               "kept by greedy L1 thinning to 10 % per maneuver (Eq. 1)"),
        Column(MANEUVER_EPSILON, (A,), "float32", "array", "Eq. 1's epsilon per maneuver"),
        Column(RECOVERED, (A,), "bool", "array", "the maneuver recovered perception"),
        Column(RECOVERY_PROBE, (A,), "int16", "array", "probe row of the recovery (-1)"),
        Column(CRASHED, (A,), "bool", "array", "the maneuver ended in a crash"),
        Column(EXECUTED, (), "int8", "scalar", "maneuver the flight executed (uniform draw)"),
        Column(FAMILY, (), "str", "str", "situation family (condition)"),
        Column(SITUATION, (), "str", "str", "the situation's drawn parameters (JSON)"),
        Column(START_X, (), "float32", "scalar", "start along the route [m]"),
        Column(FLIGHT_S, (), "float32", "scalar", "simulated flight before the alert [s]"),
        Column(TRIGGER_POSE, (4,), "float32", "array", "pose at the alert [m, rad]"),
        Column(TRIGGER_MAP, (MAP_FEATURE_DIM,), "float32", "array",
               "the vehicle's own obstacle map at the alert, vehicle frame: left-minus-right "
               "and mean sector statistics (sim.forest.map_features)", optional=True),
        Column(SEED, (), "int64", "scalar", "the sample's seed: forest, situation, flight"),
        Column(SAMPLE_INDEX, (), "int64", "scalar", "index i of the sample in its job"),
        Column(TIME_SAMPLE, (), "float64", "scalar", "wall seconds to produce the sample",
               deterministic=False),
    )
