"""Forest flights recorded frame by frame: the introspection network's training data.

One sample is one forest flown for ``seconds`` under a drawn situation
(:mod:`datagen.forest_conditions`) by the deliberative planner with no recovery maneuvers:
every camera frame as a thumbnail, its ground-truth perception-failure labels
(:data:`LABELS`, from rendered true depth), and the flight segment it belongs to (a new
segment starts after each intervention: no motion history across a reset).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from datagen import forest_layout as FL
from datagen.forest_conditions import Situation, draw
from datagen.forest_layout import LABELS, FramesConfig
from sim.forest.config import SimConfig


def labels_of(obs: Any) -> np.ndarray:
    """(len(LABELS),) int8 ground-truth failure labels of one observation (1 failed)."""
    return label_row(obs.label)


def label_row(depth_label: Any) -> np.ndarray:
    """(len(LABELS),) int8 row of a frame's depth-quality label (1 failed)."""
    return np.array([int(bool(depth_label.failed))], np.int8)


def thumbnail(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """The stored thumbnail (height, width, 3) uint8 of a camera frame (area averaging)."""
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)


def measured(cfg: SimConfig, depth_label: bool = True, trajectory_label: bool = False
             ) -> SimConfig:
    """``cfg`` measuring only what the forest datasets store: the band depth quality is
    never stored and the trajectory label only when it is one of :data:`LABELS`, so both
    are switched off (they only measure: the flight is the same frame for frame, cheaper:
    no second obstacle map fused and planned on, no band mask). ``depth_label`` False
    switches the depth-quality label off too (and the depth render where nothing else
    needs it); a collector that does so labels the frames it stores afterwards
    (:func:`datagen.forest_failures.collect_failure`). ``trajectory_label`` True measures
    the trajectory label as well (:func:`trajectory_labels`)."""
    fc = dataclasses.replace(cfg.failure, band_quality=False,
                             trajectory_label="trajectory" in LABELS or trajectory_label,
                             depth_label=cfg.failure.depth_label and depth_label)
    return dataclasses.replace(cfg, failure=fc)


def make_flight(situation: Situation, seed: int, distance: float,
                depth_label: bool = True, trajectory_label: bool = False) -> Any:
    """The flight of ``situation`` in forest ``seed``, measuring what the datasets store
    (:func:`measured`)."""
    from sim.forest.flight import ForestFlight

    return ForestFlight(measured(situation.cfg, depth_label, trajectory_label), seed=seed,
                        distance=distance, frame_transform=situation.frame_transform(seed))


def recorded_flight(seed: int, fc: FramesConfig, base: SimConfig,
                    trajectory_label: bool = False) -> tuple[Any, Situation, int]:
    """(flight, situation, frame count) of the recorded flight of forest ``seed``
    (:func:`fly_frames`). Situation: ``default_rng([seed, 5])``; forest and flight: ``seed``."""
    sit = draw(fc.mixture, np.random.default_rng([seed, 5]), base, extent=fc.situations)
    fl = make_flight(sit, seed, fc.seconds * sit.cfg.flight.speed + 20.0,
                     trajectory_label=trajectory_label)
    return fl, sit, fc.frames(sit.cfg.camera.fps)


def trajectory_labels(seed: int, fc: FramesConfig, base: SimConfig,
                      images: np.ndarray | None = None) -> np.ndarray:
    """(frames,) float32 trajectory label of the recorded flight of forest ``seed`` (1: the
    chosen or the best primitive misjudged, :func:`sim.forest.navigation.trajectory_label`;
    0 ok; NaN on a frame that planned nothing), from the flight flown again with that label
    on. The label only measures, so the flight is the same frame for frame; with the file's
    stored thumbnails ``images`` every frame is checked to be byte-identical to them."""
    from datagen.errors import DatasetError

    fl, _, n = recorded_flight(seed, fc, base, trajectory_label=True)
    out = np.full(n, np.nan, np.float32)
    try:
        for k in range(n):
            fl.last_traj = None
            obs = fl.step(None, record=False)
            if images is not None and not np.array_equal(
                    thumbnail(obs.image, fc.height, fc.width), images[k]):
                raise DatasetError(f"forest {seed}: frame {k} flown again differs from the "
                                   "stored one (the file was made by other code); regenerate "
                                   "the recorded flights with this version")
            if fl.last_traj is not None:
                out[k] = float(fl.last_traj.failed)
    finally:
        fl.close()
    return out


def trajectory_sidecar(path: Path) -> Path:
    """The JSON beside a trajectory-label file ``<seed>.npy`` recording the source that flew
    it (``<seed>.source.json``; :mod:`bench.paper2.pipeline` counts the stale ones)."""
    return path.with_suffix(".source.json")


def save_trajectory_labels(path: Path, labels: np.ndarray, source: str) -> None:
    """Write one recorded flight's trajectory labels (``<seed>.npy``): its sidecar first,
    recording ``source`` (the fingerprint of the source that flew it,
    ``datagen.provenance.forest_fingerprint("trajectory")``; a label file without a sidecar
    counts as unrecorded, never as this checkout's), then the array, whole or not at all."""
    path.parent.mkdir(parents=True, exist_ok=True)
    side = trajectory_sidecar(path)
    tmp = side.with_name(side.name + ".tmp")
    tmp.write_text(json.dumps({"source_fingerprint": source}))
    os.replace(tmp, side)
    tmp_npy = str(path) + ".tmp.npy"
    np.save(tmp_npy, labels)
    os.replace(tmp_npy, path)


def fly_frames(seed: int, index: int, fc: FramesConfig, base: SimConfig) -> dict[str, Any]:
    """The row of one recorded flight (module doc)."""
    return recorded_frames(seed, index, fc, base)[0]


def recorded_frames(seed: int, index: int, fc: FramesConfig, base: SimConfig,
                    trajectory: bool = False) -> tuple[dict[str, Any], np.ndarray | None]:
    """(the row of one recorded flight, its trajectory labels or None): with
    ``trajectory`` the flight is flown with the trajectory label on and the labels of
    :func:`trajectory_labels` come with the row (the label only measures: the row is the
    same, tested), so the flight need not be flown again for them."""
    t0 = time.perf_counter()
    fl, sit, n = recorded_flight(seed, fc, base, trajectory_label=trajectory)
    images = np.zeros((n, fc.height, fc.width, 3), np.uint8)
    labels = np.zeros((n, len(LABELS)), np.int8)
    segment = np.zeros(n, np.int16)
    flying = np.zeros(n, bool)
    traj = np.full(n, np.nan, np.float32) if trajectory else None
    seg = 0
    try:
        for k in range(n):
            before = fl.stats.interventions
            if traj is not None:
                fl.last_traj = None
            obs = fl.step(None, record=False)
            if traj is not None and fl.last_traj is not None:
                traj[k] = float(fl.last_traj.failed)
            images[k] = thumbnail(obs.image, fc.height, fc.width)
            labels[k] = labels_of(obs)
            segment[k] = seg
            flying[k] = True
            if fl.stats.interventions != before:
                seg += 1
        dist, inter = fl.stats.distance, fl.stats.interventions
    finally:
        fl.close()
    return {
        FL.IMAGES: images, FL.LABELS_COL: labels, FL.SEGMENT: segment, FL.FLYING: flying,
        FL.FAMILY: sit.family, FL.SITUATION: json.dumps(sit.params, sort_keys=True),
        FL.DISTANCE: np.float32(dist), FL.INTERVENTIONS: np.int32(inter),
        FL.SEED: np.int64(seed), FL.SAMPLE_INDEX: np.int64(index),
        FL.TIME_SAMPLE: np.float64(time.perf_counter() - t0),
    }, traj
