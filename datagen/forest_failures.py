"""Perception failures met in flight, each replayed with all four recovery maneuvers.

The paper's collection (Sec. IV-B): fly, and whenever introspection predicts a perception
failure, execute a maneuver and record every frame until the perception recovers or the
maneuver ends. The simulator adds the counterfactual: the state at the alert is saved
(``mj_getState``, plus the flight's Python state) and every maneuver is flown from it; one
of them, drawn uniformly, is the one "executed" (the information the paper had).

One sample is one failure. From the sample's seed: a situation
(:mod:`datagen.forest_conditions`), a forest, a start ``start_x`` along the route and an
eligibility delay; the deliberative planner flies until the failure detector raises its
alarm on ``trigger_frames`` successive frames (a sample with no alarm within
``max_seconds`` is stored with ``has_failure`` False). The detector is injected
(:class:`Detector`: the introspection network, built by the caller, since ``datagen``
does not import ``learn``); without one the ground-truth label triggers.

Recorded per maneuver: every probe frame from the end of the first hover until recovery or
the maneuver's end (thumbnails, ground-truth labels, detector features), whether and when
it recovered, and a mask of the frames kept by greedy L1 thinning (Eq. 1, 10 %) in the
detector's feature space.
"""

from __future__ import annotations

import json
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from datagen.forest_conditions import draw
from datagen.forest_frames import LABELS, labels_of, make_flight, thumbnail
from datagen.schema import Column
from sim.forest.config import SimConfig
from sim.forest.constants import MANEUVERS


class Detector(Protocol):
    """An online perception-failure detector (the introspection network)."""

    feature_dim: int  # width of ``last_features``
    response_dim: int  # width of ``response_features`` rows

    def reset(self) -> None: ...

    def push(self, image: np.ndarray) -> float:
        """The failure score of the newest frame (any size RGB)."""
        ...

    def alarm(self, score: float) -> bool: ...

    @property
    def last_features(self) -> np.ndarray:
        """(feature_dim,) features of the frame last pushed."""
        ...

    def response_features(self, thumbnails: np.ndarray) -> np.ndarray:
        """(n, response_dim) features of independent frames (no motion history)."""
        ...


DetectorFactory = Callable[[], Detector]


@dataclass(frozen=True)
class FailuresConfig:
    height: int = 60  # thumbnail [px]
    width: int = 80
    window: int = 8  # frames stored up to and including the trigger frame
    max_seconds: float = 40.0  # give up looking for a failure after this much flight [s]
    delay: tuple[float, float] = (1.0, 4.0)  # eligible after warm-up + =U(lo, hi) s of flight
    route: float = 150.0  # forest length flown along [m]
    keep: float = 0.1  # L1 thinning ratio (Eq. 1)
    mixture: str = "failures"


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
        Column("has_failure", (), "bool", "scalar", "the detector raised an alarm"),
        Column("failure_score", (), "float32", "scalar", "detector score at the trigger"),
        Column("trigger_images", (W, *img), "uint8", "image",
               "the last frames up to the trigger frame (last row), oldest first"),
        Column("trigger_valid", (W,), "bool", "array", "row holds a frame of this segment"),
        Column("trigger_scores", (W,), "float32", "array", "detector score of each frame"),
        Column("trigger_labels", (W, L), "int8", "array",
               f"ground-truth failure labels {list(LABELS)} of each frame"),
        Column("trigger_features", (W, feature_dim), "float16", "array",
               "detector features of each frame (online, with motion history)"),
        Column("trigger_response_features", (response_dim,), "float32", "array",
               "the trigger frame's response features (spatial fc7)"),
        Column("maneuver_images", (A, P, *img), "uint8", "image",
               f"probe frames of each maneuver {list(MANEUVERS)}, until recovery or end"),
        Column("maneuver_valid", (A, P), "bool", "array", "probe row recorded"),
        Column("maneuver_labels", (A, P, L), "int8", "array",
               "ground-truth labels of each probe (the recovery judgement)"),
        Column("maneuver_features", (A, P, response_dim), "float16", "array",
               "response features (spatial fc7) of each probe frame"),
        Column("maneuver_kept", (A, P), "bool", "array",
               "kept by greedy L1 thinning to 10 % per maneuver (Eq. 1)"),
        Column("maneuver_epsilon", (A,), "float32", "array", "Eq. 1's epsilon per maneuver"),
        Column("recovered", (A,), "bool", "array", "the maneuver recovered perception"),
        Column("recovery_probe", (A,), "int16", "array", "probe row of the recovery (-1)"),
        Column("crashed", (A,), "bool", "array", "the maneuver ended in a crash"),
        Column("executed", (), "int8", "scalar", "maneuver the flight executed (uniform draw)"),
        Column("family", (), "str", "str", "situation family (condition)"),
        Column("situation", (), "str", "str", "the situation's drawn parameters (JSON)"),
        Column("start_x", (), "float32", "scalar", "start along the route [m]"),
        Column("flight_s", (), "float32", "scalar", "simulated flight before the alert [s]"),
        Column("trigger_xyz_yaw", (4,), "float32", "array", "pose at the alert [m, rad]"),
        Column("seed", (), "int64", "scalar", "the sample's seed: forest, situation, flight"),
        Column("sample_index", (), "int64", "scalar", "index i of the sample in its job"),
        Column("time_sample", (), "float64", "scalar", "wall seconds to produce the sample",
               deterministic=False),
    )


def l1_thin_mask(x: np.ndarray, keep: float) -> tuple[np.ndarray, float]:
    """Greedy L1 farthest-point thinning (``learn.forest.thinning.l1_thin``, repeated here
    because ``datagen`` does not import ``learn``; a test checks they agree)."""
    n = len(x)
    mask = np.zeros(n, bool)
    if n == 0:
        return mask, math.inf
    k = max(1, math.ceil(keep * n - 1e-9))
    X = x.astype(np.float64)
    chosen, dmin, eps = [0], np.abs(X - X[0]).sum(axis=1), math.inf
    while len(chosen) < k:
        i = int(np.argmax(dmin))
        eps = float(dmin[i])
        chosen.append(i)
        dmin = np.minimum(dmin, np.abs(X - X[i]).sum(axis=1))
    mask[chosen] = True
    return mask, eps


class _GroundTruth:
    """The detector used without an introspection model: the ground-truth label."""

    feature_dim = 1
    response_dim = 1

    def __init__(self) -> None:
        self._last = np.zeros(1, np.float32)
        self.label: float = 0.0

    def reset(self) -> None:
        pass

    def push(self, image: np.ndarray) -> float:
        return self.label

    def alarm(self, score: float) -> bool:
        return score >= 0.5

    @property
    def last_features(self) -> np.ndarray:
        return self._last

    def response_features(self, thumbnails: np.ndarray) -> np.ndarray:
        return np.zeros((len(thumbnails), 1), np.float32)


def collect_failure(seed: int, index: int, fc: FailuresConfig, base: SimConfig,
                    detector: Detector | None = None) -> dict[str, Any]:
    """The row of one failure (module doc). Streams of ``seed``: situation
    ``default_rng([seed, 5])``, start and delay ``[seed, 6]``, executed maneuver
    ``[seed, 7]``; forest and flight ``seed``."""
    t0 = time.perf_counter()
    sit = draw(fc.mixture, np.random.default_rng([seed, 5]), base)
    cfg = sit.cfg
    rng = np.random.default_rng([seed, 6])
    start_x = float(rng.uniform(0.0, fc.route * 0.5))  # =U(0, route / 2) [m]
    delay = float(rng.uniform(*fc.delay))  # [s]
    executed = int(np.random.default_rng([seed, 7]).integers(len(MANEUVERS)))
    gt = detector is None
    det: Any = _GroundTruth() if detector is None else detector
    P, W, L, A = probes_per_maneuver(cfg), fc.window, len(LABELS), len(MANEUVERS)
    D, R = int(det.feature_dim), int(det.response_dim)
    img = (fc.height, fc.width, 3)
    row: dict[str, Any] = {
        "has_failure": np.bool_(False), "failure_score": np.float32(np.nan),
        "trigger_images": np.zeros((W, *img), np.uint8), "trigger_valid": np.zeros(W, bool),
        "trigger_scores": np.zeros(W, np.float32), "trigger_labels": np.zeros((W, L), np.int8),
        "trigger_features": np.zeros((W, D), np.float16),
        "trigger_response_features": np.zeros(R, np.float32),
        "maneuver_images": np.zeros((A, P, *img), np.uint8),
        "maneuver_valid": np.zeros((A, P), bool), "maneuver_labels": np.zeros((A, P, L), np.int8),
        "maneuver_features": np.zeros((A, P, R), np.float16),
        "maneuver_kept": np.zeros((A, P), bool), "maneuver_epsilon": np.zeros(A, np.float32),
        "recovered": np.zeros(A, bool), "recovery_probe": -np.ones(A, np.int16),
        "crashed": np.zeros(A, bool), "executed": np.int8(executed), "family": sit.family,
        "situation": json.dumps(sit.params, sort_keys=True), "start_x": np.float32(start_x),
        "flight_s": np.float32(0.0), "trigger_xyz_yaw": np.zeros(4, np.float32),
        "seed": np.int64(seed), "sample_index": np.int64(index),
    }
    fl = make_flight(sit, seed, start_x + fc.route)
    try:
        fl.place(fl.clear_spot(start_x, 0.0), 0.0)
        det.reset()
        window: deque[tuple[np.ndarray, float, np.ndarray, np.ndarray]] = deque(maxlen=W)
        eligible = cfg.flight.warmup_frames + int(round(delay * cfg.camera.fps))
        streak, since, found = 0, 0, False
        frames = int(round(fc.max_seconds * cfg.camera.fps))
        for k in range(frames):
            obs = fl.observe()
            fl.monitor(obs.label)
            lab = labels_of(obs)
            if gt:
                det.label = float(lab[0])
            score = float(det.push(obs.image))
            window.append((thumbnail(obs.image, fc.height, fc.width), score,
                           lab, np.asarray(det.last_features, np.float16)))
            since += 1
            streak = streak + 1 if det.alarm(score) else 0
            if streak >= cfg.flight.trigger_frames and since > eligible:
                found = True
                row["flight_s"] = np.float32((k + 1) / cfg.camera.fps)
                break
            fl.fly_frame(obs)
            event = ("crash" if fl.crashed() else
                     "too_close" if fl.trunk_clearance() < cfg.flight.safety_distance else "")
            if event:
                fl.intervene(event)
                det.reset()
                window.clear()
                streak, since = 0, 0
        if found:
            _fill_failure(row, fl, det, window, fc, P)
    finally:
        fl.close()
    row["time_sample"] = np.float64(time.perf_counter() - t0)
    return row


def _fill_failure(row: dict[str, Any], fl: Any, det: Any, window: deque[Any],
                  fc: FailuresConfig, P: int) -> None:
    W = fc.window
    off = W - len(window)
    for j, (th, sc, lab, feat) in enumerate(window):
        row["trigger_images"][off + j] = th
        row["trigger_valid"][off + j] = True
        row["trigger_scores"][off + j] = sc
        row["trigger_labels"][off + j] = lab
        row["trigger_features"][off + j] = feat
    row["has_failure"] = np.bool_(True)
    row["failure_score"] = np.float32(window[-1][1])
    row["trigger_response_features"] = det.response_features(window[-1][0][None])[0]
    p = fl.pos()
    row["trigger_xyz_yaw"] = np.array([*p, fl.yaw()], np.float32)
    for a, res, probes in counterfactual_frames(fl, fc):
        n = min(len(probes), P)
        for j in range(n):
            row["maneuver_images"][a, j] = probes[j][0]
            row["maneuver_labels"][a, j] = probes[j][1]
        row["maneuver_valid"][a, :n] = True
        row["recovered"][a] = res.recovered
        row["recovery_probe"][a] = n - 1 if res.recovered else -1
        row["crashed"][a] = res.crashed
        if n:
            f = det.response_features(row["maneuver_images"][a, :n])
            row["maneuver_features"][a, :n] = f
            mask, eps = l1_thin_mask(np.asarray(f, np.float32), fc.keep)
            row["maneuver_kept"][a, :n] = mask
            row["maneuver_epsilon"][a] = eps if math.isfinite(eps) else 0.0


def counterfactual_frames(
    fl: Any, fc: FailuresConfig
) -> list[tuple[int, Any, list[tuple[np.ndarray, np.ndarray]]]]:
    """Fly every maneuver from the current state (restored afterwards), recording each
    probe frame (thumbnail, labels) until recovery or the end: [(index, result, probes)]."""
    snap = fl.snapshot()
    out = []
    for a, name in enumerate(MANEUVERS):
        fl.restore(snap)
        probes: list[tuple[np.ndarray, np.ndarray]] = []

        def on_frame(obs: Any, _row: dict[str, Any], probes: list[Any] = probes) -> None:
            probes.append((thumbnail(obs.image, fc.height, fc.width), labels_of(obs)))

        fl.on_frame = on_frame
        try:
            res = fl.run_maneuver(name, stop_on_recovery=True, record=True)
        finally:
            fl.on_frame = None
            fl.log.clear()
        out.append((a, res, probes))
    fl.restore(snap)
    return out
