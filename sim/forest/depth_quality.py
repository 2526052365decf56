"""How good a depth map is where the planner looks, measured against rendered depth.

The *planner's band*: pixels whose rendered point lies within ``max_range`` (default the
primitive length, 6 m) of the camera, between ``min_height`` and ``altitude +
altitude_band`` (what the planner treats as obstacles). Over those pixels:
``coverage`` is the fraction with an estimate, ``rel_error`` the median of
``|z_est - z_true| / z_true`` over the covered ones. A sparse estimate (points) is measured
on the pixels it covers (one pixel per point); its coverage is therefore tiny by
construction and comparable only with itself.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sim.forest.camera import CameraPose


class DepthQuality(NamedTuple):
    coverage: float  # fraction of band pixels with an estimate (nan: no band pixels)
    rel_error: float  # median relative error of the covered band pixels (nan: none)
    band_pixels: int


def band_mask(
    true_depth: np.ndarray,
    pose: CameraPose,
    K: np.ndarray,
    *,
    min_height: float,
    max_height: float,
    max_range: float = 6.0,
) -> np.ndarray:
    """(h, w) bool: pixels whose rendered point is an obstacle the planner would consider."""
    h, w = true_depth.shape
    v, u = np.mgrid[0:h, 0:w]
    Kinv = np.linalg.inv(K)
    rays = np.stack([u, v, np.ones_like(u)], axis=-1).astype(float) @ Kinv.T
    P = (rays * true_depth[..., None]) @ pose.R.T + pose.t
    rng = np.linalg.norm(P - pose.t, axis=-1)
    return (rng < max_range) & (P[..., 2] > min_height) & (P[..., 2] < max_height)


def quality(est_depth: np.ndarray, true_depth: np.ndarray, band: np.ndarray) -> DepthQuality:
    n = int(band.sum())
    if n == 0:
        return DepthQuality(float("nan"), float("nan"), 0)
    cov = band & np.isfinite(est_depth)
    if not cov.any():
        return DepthQuality(0.0, float("nan"), n)
    err = np.abs(est_depth[cov] - true_depth[cov]) / true_depth[cov]
    return DepthQuality(float(cov.sum() / n), float(np.median(err)), n)


def sparse_to_map(uv: np.ndarray, depth: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """A sparse estimate as a depth map: one pixel per point, NaN elsewhere."""
    out = np.full(shape, np.nan, np.float32)
    if len(uv):
        u = np.clip(np.rint(uv[:, 0]).astype(int), 0, shape[1] - 1)
        v = np.clip(np.rint(uv[:, 1]).astype(int), 0, shape[0] - 1)
        out[v, u] = depth
    return out
