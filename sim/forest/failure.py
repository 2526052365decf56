"""Ground-truth perception failure per frame, against the rendered true depth.

A frame's depth estimate fails when the median relative depth error of its points exceeds
``max_rel_error``, or its coverage (the fraction of image cells showing structure closer
than ``structure_depth`` that hold at least one estimated point) is below ``min_coverage``,
or it has fewer than ``min_points`` points. The true depth of a point is taken as the
closest, in relative terms, of the rendered z-depth at its pixel and of the 3x3 minimum and
maximum around it, so a corner on a silhouette is judged against either surface.
:class:`FailureMonitor` optionally holds the flag for ``hold_frames`` after it clears.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from sim.forest.config import FailureConfig
from sim.forest.perception import DepthEstimate


class FailureLabel(NamedTuple):
    failed: bool
    rel_error: float  # median relative depth error (nan with no points)
    coverage: float  # 0..1 (nan: not measured, the depth-quality label was off)
    n_points: int
    reason: str  # "", "error", "coverage", "points" (first reason that applies)


def point_errors(est: DepthEstimate, depth: np.ndarray) -> np.ndarray:
    """Relative depth error (n,) of each estimated point against the true depth image."""
    if len(est.depth) == 0:
        return np.zeros(0)
    h, w = depth.shape
    u = np.clip(np.rint(est.uv[:, 0]).astype(int), 0, w - 1)
    v = np.clip(np.rint(est.uv[:, 1]).astype(int), 0, h - 1)
    k = np.ones((3, 3), np.uint8)
    cands = np.stack(
        [depth[v, u], cv2.erode(depth, k)[v, u], cv2.dilate(depth, k)[v, u]], axis=1
    )  # (n, 3)
    return np.min(np.abs(est.depth[:, None] - cands) / cands, axis=1)


def coverage(est: DepthEstimate, depth: np.ndarray, cfg: FailureConfig) -> float:
    h, w = depth.shape
    rows, cols = cfg.grid
    cell_med = np.array(
        [
            [
                np.median(
                    depth[r * h // rows : (r + 1) * h // rows, c * w // cols : (c + 1) * w // cols]
                )
                for c in range(cols)
            ]
            for r in range(rows)
        ]
    )
    structure = cell_med < cfg.structure_depth
    if not structure.any():
        return 0.0
    hit = np.zeros((rows, cols), bool)
    if len(est.uv):
        r = np.clip((est.uv[:, 1] * rows / h).astype(int), 0, rows - 1)
        c = np.clip((est.uv[:, 0] * cols / w).astype(int), 0, cols - 1)
        hit[r, c] = True
    return float((hit & structure).sum() / structure.sum())


def label(est: DepthEstimate, depth: np.ndarray, cfg: FailureConfig) -> FailureLabel:
    """The failure label of one frame's estimate given the true z-depth (h, w) [m]."""
    err = point_errors(est, depth)
    med = float(np.median(err)) if len(err) else float("nan")
    cov = coverage(est, depth, cfg)
    n = len(err)
    reason = ""
    if n < cfg.min_points:
        reason = "points"
    elif med > cfg.max_rel_error:
        reason = "error"
    elif cov < cfg.min_coverage:
        reason = "coverage"
    return FailureLabel(bool(reason), med, cov, n, reason)


class FailureMonitor:
    """Applies ``hold_frames``: the flag stays raised that many frames after it clears."""

    def __init__(self, cfg: FailureConfig) -> None:
        self.cfg = cfg
        self.since_fail = 10**9

    def __call__(self, lab: FailureLabel) -> bool:
        self.since_fail = 0 if lab.failed else self.since_fail + 1
        return self.since_fail <= self.cfg.hold_frames

    def get_state(self) -> int:
        return self.since_fail

    def set_state(self, s: int) -> None:
        self.since_fail = s
