"""Monocular depth from motion: sparse GFTT corners + pyramidal LK, triangulated with odometry.

Per frame, :class:`DepthFromMotion` picks as reference the newest buffered frame at least
``min_baseline`` behind the current camera (else the oldest one), detects Shi-Tomasi corners
in it, tracks them into the current frame with pyramidal Lucas-Kanade, and triangulates each
track with the two known camera poses (the vehicle's odometry; simulated exactly unless
``odometry_noise`` > 0). Outliers are rejected by a forward-backward LK check, positive
depth in both views, a minimum parallax angle, the reprojection error and a depth range.
The result is a sparse depth estimate (pixel, z-depth) in the current camera.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import cv2
import numpy as np

from sim.forest.camera import CameraPose
from sim.forest.config import PerceptionConfig


class DepthEstimate(NamedTuple):
    """Sparse depth in the current camera."""

    uv: np.ndarray  # (n, 2) pixels in the current image [px]
    depth: np.ndarray  # (n,) z-depth in the current camera [m]
    points: np.ndarray  # (n, 3) the same points in the world [m]
    n_tracked: int  # tracks that survived LK and the forward-backward check
    baseline: float  # distance between the reference and current camera [m]

    @staticmethod
    def empty(baseline: float = 0.0) -> DepthEstimate:
        return DepthEstimate(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 3)), 0, baseline)


class _Frame(NamedTuple):
    gray: np.ndarray  # (h, w) uint8
    pose: CameraPose
    corners: np.ndarray  # (n, 1, 2) float32 GFTT corners of this frame


def _projection(K: np.ndarray, pose: CameraPose) -> np.ndarray:
    Rcw = pose.R.T
    return K @ np.hstack([Rcw, (-Rcw @ pose.t)[:, None]])


class DepthFromMotion:
    """Sliding-window two-view depth from motion (see module docstring)."""

    def __init__(self, cfg: PerceptionConfig, K: np.ndarray) -> None:
        self.cfg = cfg
        self.K = np.asarray(K, float)
        self.buffer: list[_Frame] = []
        self._criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.03)

    # -- state for branching -------------------------------------------------------------
    def get_state(self) -> list[_Frame]:
        return list(self.buffer)  # frames are never mutated: a shallow copy is a snapshot

    def set_state(self, state: list[_Frame]) -> None:
        self.buffer = list(state)

    def reset(self) -> None:
        self.buffer = []

    # -- estimation ----------------------------------------------------------------------
    def corners(self, gray: np.ndarray) -> np.ndarray:
        c = cv2.goodFeaturesToTrack(
            gray, self.cfg.max_corners, self.cfg.quality, self.cfg.min_distance, blockSize=5
        )
        return np.zeros((0, 1, 2), np.float32) if c is None else c.astype(np.float32)

    def _lk(self, a: np.ndarray, b: np.ndarray, p: np.ndarray) -> tuple[Any, Any, Any]:
        w = self.cfg.lk_window
        return cv2.calcOpticalFlowPyrLK(  # type: ignore[call-overload]
            a, b, p, None, winSize=(w, w), maxLevel=self.cfg.lk_levels, criteria=self._criteria
        )

    def update(
        self, gray: np.ndarray, pose: CameraPose, rng: np.random.Generator | None = None
    ) -> DepthEstimate:
        """Add the current frame and return its depth estimate."""
        frame = _Frame(gray, pose, self.corners(gray))
        est = DepthEstimate.empty()
        if self.buffer:
            ref = self.buffer[0]
            for f in reversed(self.buffer):
                if np.linalg.norm(f.pose.t - pose.t) >= self.cfg.min_baseline:
                    ref = f
                    break
            est = self.pair(ref.gray, ref.pose, gray, pose, ref.corners, rng)
        self.buffer.append(frame)
        if len(self.buffer) > self.cfg.max_lookback:
            self.buffer.pop(0)
        return est

    def pair(
        self,
        gray_ref: np.ndarray,
        pose_ref: CameraPose,
        gray_cur: np.ndarray,
        pose_cur: CameraPose,
        corners_ref: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
    ) -> DepthEstimate:
        """Two-view estimate: corners of the reference tracked into, and depth in, the current."""
        cfg = self.cfg
        baseline = float(np.linalg.norm(pose_cur.t - pose_ref.t))
        p0 = self.corners(gray_ref) if corners_ref is None else corners_ref
        if len(p0) < 8 or baseline < 1e-4:
            return DepthEstimate.empty(baseline)
        p1, st, _ = self._lk(gray_ref, gray_cur, p0)
        if p1 is None:
            return DepthEstimate.empty(baseline)
        pb, stb, _ = self._lk(gray_cur, gray_ref, p1)
        fb = np.linalg.norm((pb - p0).reshape(-1, 2), axis=1)
        ok = (st.ravel() == 1) & (stb.ravel() == 1) & (fb < cfg.fb_max_px)
        h, w = gray_cur.shape
        q = p1.reshape(-1, 2)
        ok &= (q[:, 0] >= 0) & (q[:, 0] < w - 1) & (q[:, 1] >= 0) & (q[:, 1] < h - 1)
        a = p0.reshape(-1, 2)[ok].astype(np.float64)
        b = q[ok].astype(np.float64)
        n_tracked = int(ok.sum())
        if n_tracked < 8:
            return DepthEstimate(
                np.zeros((0, 2)), np.zeros(0), np.zeros((0, 3)), n_tracked, baseline
            )
        pref = pose_ref
        if cfg.odometry_noise > 0 and rng is not None:
            # odometry error of the reference position =N(0, odometry_noise^2) per axis
            pref = CameraPose(pose_ref.R, pose_ref.t + rng.normal(0.0, cfg.odometry_noise, 3))
        P0, P1 = _projection(self.K, pref), _projection(self.K, pose_cur)
        X = cv2.triangulatePoints(P0, P1, a.T, b.T)
        X = (X[:3] / np.where(np.abs(X[3]) < 1e-12, 1e-12, X[3])).T  # (n, 3) world
        c0 = (X - pref.t) @ pref.R  # in the reference camera
        c1 = (X - pose_cur.t) @ pose_cur.R  # in the current camera
        valid = (c0[:, 2] > 0.1) & (c1[:, 2] > 0.1) & (c1[:, 2] < cfg.max_depth)
        r0 = X - pref.t
        r1 = X - pose_cur.t
        cosang = np.sum(r0 * r1, axis=1) / (
            np.linalg.norm(r0, axis=1) * np.linalg.norm(r1, axis=1) + 1e-12
        )
        valid &= cosang < math.cos(math.radians(cfg.min_parallax_deg))
        with np.errstate(divide="ignore", invalid="ignore"):
            u0 = c0 @ self.K.T
            u1 = c1 @ self.K.T
            e0 = np.linalg.norm(u0[:, :2] / u0[:, 2:3] - a, axis=1)
            e1 = np.linalg.norm(u1[:, :2] / u1[:, 2:3] - b, axis=1)
        valid &= (e0 < cfg.max_reproj_px) & (e1 < cfg.max_reproj_px)
        return DepthEstimate(b[valid], c1[valid, 2], X[valid], n_tracked, baseline)
