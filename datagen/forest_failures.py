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

With a detector and a planner flying on a depth map (the semidense and stereo sources),
the flight to the alarm is flown without ground-truth labels (no true-depth render where
nothing else needs it, no depth-quality label): only the ``window`` frames stored need
them, and they are made at the alarm from the saved pose and depth map, the same labels
as a labelled flight's (tested). A sample without an alarm is a whole flight, and most
of a collection's cost.

At the alarm the sample also keeps the vehicle's own obstacle map in its frame
(``trigger_map_features``, :func:`sim.forest.map_features.map_features`: which side its map
has free, from its own depth estimate; a response input the robot has).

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
from typing import Any, Protocol

import numpy as np

from datagen import forest_layout as FL
from datagen.forest_conditions import draw
from datagen.forest_frames import label_row, labels_of, make_flight, thumbnail
from datagen.forest_layout import LABELS, FailuresConfig, probes_per_maneuver
from sim.forest.config import SimConfig
from sim.forest.constants import MANEUVERS
from sim.forest.map_features import MAP_FEATURE_DIM, map_features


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
                    detector: Detector | None = None,
                    label_later: bool = True) -> dict[str, Any]:
    """The row of one failure (module doc). Streams of ``seed``: situation
    ``default_rng([seed, 5])``, start and delay ``[seed, 6]``, executed maneuver
    ``[seed, 7]``; forest and flight ``seed``. ``label_later`` False labels every flight
    frame as it is flown (the same row; 61 instead of 43 ms CPU per flight frame, measured
    in docs/paper2.md; for the test that says so)."""
    t0 = time.perf_counter()
    sit = draw(fc.mixture, np.random.default_rng([seed, 5]), base, extent=fc.situations)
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
        FL.HAS_FAILURE: np.bool_(False), FL.FAILURE_SCORE: np.float32(np.nan),
        FL.TRIGGER_IMAGES: np.zeros((W, *img), np.uint8), FL.TRIGGER_VALID: np.zeros(W, bool),
        FL.TRIGGER_SCORES: np.zeros(W, np.float32), FL.TRIGGER_LABELS: np.zeros((W, L), np.int8),
        FL.TRIGGER_FEATURES: np.zeros((W, D), np.float16),
        FL.TRIGGER_RESPONSE: np.zeros(R, np.float32),
        FL.MANEUVER_IMAGES: np.zeros((A, P, *img), np.uint8),
        FL.MANEUVER_VALID: np.zeros((A, P), bool), FL.MANEUVER_LABELS: np.zeros((A, P, L), np.int8),
        FL.MANEUVER_FEATURES: np.zeros((A, P, R), np.float16),
        FL.MANEUVER_KEPT: np.zeros((A, P), bool), FL.MANEUVER_EPSILON: np.zeros(A, np.float32),
        FL.RECOVERED: np.zeros(A, bool), FL.RECOVERY_PROBE: -np.ones(A, np.int16),
        FL.CRASHED: np.zeros(A, bool), FL.EXECUTED: np.int8(executed), FL.FAMILY: sit.family,
        FL.SITUATION: json.dumps(sit.params, sort_keys=True), FL.START_X: np.float32(start_x),
        FL.FLIGHT_S: np.float32(0.0), FL.TRIGGER_POSE: np.zeros(4, np.float32),
        FL.TRIGGER_MAP: np.zeros(MAP_FEATURE_DIM, np.float32),
        FL.SEED: np.int64(seed), FL.SAMPLE_INDEX: np.int64(index),
    }
    # Flown label-free to the alarm when a detector triggers and the planner's depth is a
    # map (semidense, stereo): only the window's frames need labels, made at the alarm
    # (_WindowLabels), bit-identical to labelling every frame.
    later = label_later and not gt and cfg.planner.depth_source in ("semidense", "stereo")
    fl = make_flight(sit, seed, start_x + fc.route, depth_label=not later)
    try:
        fl.place(fl.clear_spot(start_x, 0.0), 0.0)
        det.reset()
        window: deque[tuple[np.ndarray, float, Any, np.ndarray]] = deque(maxlen=W)
        labeller = _WindowLabels(fl) if later else None
        eligible = cfg.flight.warmup_frames + int(round(delay * cfg.camera.fps))
        streak, since, found = 0, 0, False
        frames = int(round(fc.max_seconds * cfg.camera.fps))
        for k in range(frames):
            obs = fl.observe()
            fl.monitor(obs.label)
            lab: Any = labels_of(obs) if labeller is None else labeller.keep(fl, obs)
            if gt:
                det.label = float(lab[0])
            score = float(det.push(obs.image))
            window.append((thumbnail(obs.image, fc.height, fc.width), score,
                           lab, np.asarray(det.last_features, np.float16)))
            since += 1
            streak = streak + 1 if det.alarm(score) else 0
            if streak >= cfg.flight.trigger_frames and since > eligible:
                found = True
                row[FL.FLIGHT_S] = np.float32((k + 1) / cfg.camera.fps)
                break
            fl.fly_frame(obs)
            event = ("crash" if fl.crashed() else
                     "too_close" if fl.too_close() else "")
            if event:
                fl.intervene(event)
                det.reset()
                window.clear()
                streak, since = 0, 0
        if found:
            if labeller is not None:
                window = deque(((th, sc, labeller.label(lab), f) for th, sc, lab, f in window),
                               maxlen=W)
            _fill_failure(row, fl, det, window, fc, P)
    finally:
        fl.close()
    row[FL.TIME_SAMPLE] = np.float64(time.perf_counter() - t0)
    return row


class _WindowLabels:
    """Ground-truth labels of a label-free flight's frames, made only for the frames kept.

    :meth:`keep` saves what a frame's depth-quality label needs (the vehicle's pose, the
    planner's depth map, the rendered true depth if the frame had it, e.g. for glare);
    :meth:`label` renders the true depth at that pose in a scratch ``MjData`` when the
    frame did not and labels the map as :func:`sim.forest.observation.observe` would
    have (:func:`sim.forest.observation.map_label`, the same function): rendering is a
    pure function of the pose, so the labels are the ones of a labelled flight."""

    def __init__(self, fl: Any) -> None:
        from sim._mujoco import mujoco

        self.fl = fl
        self.scratch = mujoco.MjData(fl.model)

    def keep(self, fl: Any, obs: Any) -> tuple[np.ndarray, np.ndarray, Any, np.ndarray | None]:
        depth = obs.depth if obs.depth.size else None
        return fl.data.qpos.copy(), obs.est_depth, obs.pose, depth

    def label(self, kept: tuple[np.ndarray, np.ndarray, Any, np.ndarray | None]) -> np.ndarray:
        from sim.forest.observation import map_label, render

        qpos, est_depth, pose, depth = kept
        fl = self.fl
        if depth is None:
            self.scratch.qpos[:] = qpos
            depth = render(fl.model, self.scratch, fl.quad, fl.images, needs=(False, True)).depth
        _, lab = map_label(est_depth, depth, pose, fl.images.camera.K, fl.cfg.failure)
        return label_row(lab)


def alarm_map_features(fl: Any) -> np.ndarray:
    """(16,) float32 the flight's own obstacle-map features where it stands
    (:func:`sim.forest.map_features.map_features` of ``fl.nav.map`` at its position and body
    heading); read only, the flight's state is untouched. The collector stores them at the
    alarm, the learned response's flight computes them at its choice
    (``learn.forest.systems``)."""
    return map_features(fl.nav.map, fl.pos(), fl.yaw())


def _fill_failure(row: dict[str, Any], fl: Any, det: Any, window: deque[Any],
                  fc: FailuresConfig, P: int) -> None:
    W = fc.window
    off = W - len(window)
    for j, (th, sc, lab, feat) in enumerate(window):
        row[FL.TRIGGER_IMAGES][off + j] = th
        row[FL.TRIGGER_VALID][off + j] = True
        row[FL.TRIGGER_SCORES][off + j] = sc
        row[FL.TRIGGER_LABELS][off + j] = lab
        row[FL.TRIGGER_FEATURES][off + j] = feat
    row[FL.HAS_FAILURE] = np.bool_(True)
    row[FL.FAILURE_SCORE] = np.float32(window[-1][1])
    row[FL.TRIGGER_RESPONSE] = det.response_features(window[-1][0][None])[0]
    p = fl.pos()
    row[FL.TRIGGER_POSE] = np.array([*p, fl.yaw()], np.float32)
    row[FL.TRIGGER_MAP] = alarm_map_features(fl)
    for a, res, probes in counterfactual_frames(fl, fc):
        n = min(len(probes), P)
        for j in range(n):
            row[FL.MANEUVER_IMAGES][a, j] = probes[j][0]
            row[FL.MANEUVER_LABELS][a, j] = probes[j][1]
        row[FL.MANEUVER_VALID][a, :n] = True
        row[FL.RECOVERED][a] = res.recovered
        row[FL.RECOVERY_PROBE][a] = n - 1 if res.recovered else -1
        row[FL.CRASHED][a] = res.crashed
        if n:
            f = det.response_features(row[FL.MANEUVER_IMAGES][a, :n])
            row[FL.MANEUVER_FEATURES][a, :n] = f
            mask, eps = l1_thin_mask(np.asarray(f, np.float32), fc.keep)
            row[FL.MANEUVER_KEPT][a, :n] = mask
            row[FL.MANEUVER_EPSILON][a] = eps if math.isfinite(eps) else 0.0


def counterfactual_frames(
    fl: Any, fc: FailuresConfig
) -> list[tuple[int, Any, list[tuple[np.ndarray, np.ndarray]]]]:
    """Fly every maneuver from the current state (restored afterwards), recording each
    probe frame (thumbnail, labels) until recovery or the end: [(index, result, probes)].
    Only the image and label of a probe are read, so the probes render no true depth of
    the current view where glare does not need it (the same rows)."""
    snap = fl.snapshot()
    out = []
    for a, name in enumerate(MANEUVERS):
        fl.restore(snap)
        probes: list[tuple[np.ndarray, np.ndarray]] = []

        def on_frame(obs: Any, _rec: Any, probes: list[Any] = probes) -> None:
            probes.append((thumbnail(obs.image, fc.height, fc.width), labels_of(obs)))

        fl.on_frame = on_frame
        fl.on_frame_depth = False  # it reads the image and the label
        try:
            res = fl.run_maneuver(name, stop_on_recovery=True, record=True)
        finally:
            fl.on_frame = None
            fl.on_frame_depth = True
            fl.log.clear()
        out.append((a, res, probes))
    fl.restore(snap)
    return out
