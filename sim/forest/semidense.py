"""Semi-dense monocular inverse depth, filtered over frames with the known odometry.

The paper's deliberative system (its [14], after LSD-SLAM's semi-dense mapping) keeps an
inverse depth with a variance for every *high-gradient* pixel of the current image, and
refines it frame after frame. :class:`SemiDenseDepth` does the same on OpenCV:

1. **Propagate.** The previous frame's inverse-depth map is moved into the current camera
   with the known relative pose (each pixel back-projected, transformed, re-projected;
   a z-buffer keeps the nearest surface). Variance: ``var * (rho_new / rho_old)^4`` (the
   inverse-depth Jacobian of the depth change) plus ``predict_var`` (LSD-SLAM's
   prediction noise).
2. **Observe.** Dense optical flow (``cv2.DISOpticalFlow``, preset ``dis_preset``) from
   the current frame to a reference frame at least ``min_baseline`` behind gives, for
   every pixel whose Sobel gradient exceeds ``min_gradient``, a match; with
   ``fb_max_px`` > 0 the flow back must return within that many pixels (matches across
   an occlusion edge, where flow smooths foreground into background, fail it). With the
   two poses known, the match is triangulated *along its epipolar line*: the inverse
   depth rho minimising the image distance between the match and the projection of the
   ray point at rho (closed form).
   Matches farther than ``max_epipolar_px`` from the epipolar line are outliers.
   The observation's variance is ``sigma_px^2 / |d x_ref / d rho|^2``, where ``sigma_px``
   combines the flow noise with LSD-SLAM's geometric error (a gradient parallel to the
   epipolar line cannot locate the match along it: ``flow_px / max(|cos angle|, 0.2)``).
   Near the focus of expansion ``|d x / d rho|`` is tiny, so those pixels get a huge
   variance: the no-parallax cone is *unobserved*, not wrongly observed.
3. **Fuse.** Where a prior exists, observation and prior are multiplied as Gaussians; when
   they disagree by more than ``outlier_sigma`` standard deviations, the more certain one
   wins (the other is discarded). A pixel is reported once its inverse-depth standard
   deviation relative to its inverse depth (= relative depth std) is below
   ``max_rel_std`` and its depth is within ``max_depth``.

Output: an (h, w) float32 z-depth map with NaN where there is no confident estimate.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import cv2
import numpy as np

from sim.forest.camera import CameraPose
from sim.forest.config import SemiDenseConfig


class _Ref(NamedTuple):
    gray: np.ndarray
    pose: CameraPose


class SemiDenseState(NamedTuple):
    rho: np.ndarray  # (h, w) inverse depth [1/m] in the last frame's camera (nan: none)
    var: np.ndarray  # (h, w) its variance
    pose: CameraPose | None  # the last frame's pose
    refs: tuple[_Ref, ...]


class SemiDenseDepth:
    """Per-pixel inverse-depth filter (see module docstring)."""

    def __init__(self, cfg: SemiDenseConfig, K: np.ndarray, shape: tuple[int, int]) -> None:
        self.cfg = cfg
        self.K = np.asarray(K, float)
        self.Kinv = np.linalg.inv(self.K)
        self.h, self.w = shape
        v, u = np.mgrid[0 : self.h, 0 : self.w]
        self.uv1 = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=0).astype(float)
        self.rays = self.Kinv @ self.uv1  # (3, h*w) rays with z = 1
        preset = {"fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
                  "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}[cfg.dis_preset]
        self.dis = cv2.DISOpticalFlow.create(preset)
        self.dis.setUseSpatialPropagation(True)
        self.reset()

    # -- state for branching -------------------------------------------------------------
    def reset(self) -> None:
        self.rho = np.full((self.h, self.w), np.nan, np.float32)
        self.var = np.full((self.h, self.w), np.nan, np.float32)
        self.pose: CameraPose | None = None
        self.refs: list[_Ref] = []

    def get_state(self) -> SemiDenseState:
        return SemiDenseState(self.rho.copy(), self.var.copy(), self.pose, tuple(self.refs))

    def set_state(self, s: Any) -> None:
        self.rho, self.var = s.rho.copy(), s.var.copy()
        self.pose, self.refs = s.pose, list(s.refs)

    # -- steps ---------------------------------------------------------------------------
    def _propagate(self, pose: CameraPose) -> None:
        if self.pose is None:
            return
        ok = np.isfinite(self.rho.ravel()) & (self.rho.ravel() > 1e-4)
        if not ok.any():
            return
        idx = np.flatnonzero(ok)
        rho0 = self.rho.ravel()[idx].astype(float)
        var0 = self.var.ravel()[idx].astype(float)
        Xc = self.rays[:, idx] / rho0  # previous camera
        Xw = self.pose.R @ Xc + self.pose.t[:, None]
        X1 = pose.R.T @ (Xw - pose.t[:, None])
        z = X1[2]
        front = z > 0.05
        p = self.K @ X1[:, front]
        u = np.rint(p[0] / p[2]).astype(int)
        v = np.rint(p[1] / p[2]).astype(int)
        rho1 = 1.0 / z[front]
        var1 = var0[front] * (rho1 / rho0[front]) ** 4 + self.cfg.predict_var
        inside = (u >= 0) & (u < self.w) & (v >= 0) & (v < self.h)
        u, v, rho1, var1 = u[inside], v[inside], rho1[inside], var1[inside]
        rho = np.full(self.h * self.w, np.nan, np.float32)
        var = np.full(self.h * self.w, np.nan, np.float32)
        order = np.argsort(rho1)  # ascending: the nearest surface is written last and wins
        flat = v[order] * self.w + u[order]
        rho[flat] = rho1[order]
        var[flat] = var1[order]
        self.rho, self.var = rho.reshape(self.h, self.w), var.reshape(self.h, self.w)

    def _reference(self, pose: CameraPose) -> _Ref | None:
        for r in reversed(self.refs):
            if np.linalg.norm(r.pose.t - pose.t) >= self.cfg.min_baseline:
                return r
        oldest = self.refs[0] if self.refs else None
        if oldest is not None and (
            np.linalg.norm(oldest.pose.t - pose.t) >= 0.25 * self.cfg.min_baseline
        ):
            return oldest
        return None

    def _observe(self, gray: np.ndarray, pose: CameraPose, ref: _Ref) -> tuple[np.ndarray, ...]:
        """(flat pixel index, inverse depth, variance) of this frame's observations."""
        cfg = self.cfg
        gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3) / 8.0
        gy = cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3) / 8.0
        mag = np.hypot(gx, gy)
        sel = np.flatnonzero(mag.ravel() > cfg.min_gradient)
        if len(sel) == 0:
            return (np.zeros(0, int), np.zeros(0), np.zeros(0))
        flow = self.dis.calc(gray, ref.gray, None)  # type: ignore[call-overload]  # cur -> ref
        fx = flow[..., 0].ravel()[sel].astype(float)
        fy = flow[..., 1].ravel()[sel].astype(float)
        xr = self.uv1[0, sel] + fx
        yr = self.uv1[1, sel] + fy
        fb_ok = np.ones(len(sel), bool)
        if cfg.fb_max_px > 0:  # forward-backward consistency: occlusion edges fail it
            back = self.dis.calc(ref.gray, gray, None)  # type: ignore[call-overload]
            ui = np.clip(np.rint(xr).astype(int), 0, self.w - 1)
            vi = np.clip(np.rint(yr).astype(int), 0, self.h - 1)
            bx, by = back[vi, ui, 0], back[vi, ui, 1]
            fb_ok = np.hypot(fx + bx, fy + by) < cfg.fb_max_px
        # current camera -> reference camera
        R_rc = ref.pose.R.T @ pose.R
        t_rc = ref.pose.R.T @ (pose.t - ref.pose.t)
        a = self.K @ (R_rc @ self.rays[:, sel])  # (3, n): the ray's direction, projected
        b = self.K @ t_rc  # (3,)
        # x_ref(rho) = (a_xy + rho b_xy) / (a_z + rho b_z); least squares in rho
        c0 = b[0] - xr * b[2]
        c1 = b[1] - yr * b[2]
        d0 = xr * a[2] - a[0]
        d1 = yr * a[2] - a[1]
        den = c0 * c0 + c1 * c1
        rho = (c0 * d0 + c1 * d1) / np.maximum(den, 1e-12)
        zr = a[2] + rho * b[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            px = (a[0] + rho * b[0]) / zr
            py = (a[1] + rho * b[1]) / zr
            resid = np.hypot(px - xr, py - yr)
            # d x_ref / d rho
            jx = (b[0] * zr - (a[0] + rho * b[0]) * b[2]) / (zr * zr)
            jy = (b[1] * zr - (a[1] + rho * b[1]) * b[2]) / (zr * zr)
        jn = np.hypot(jx, jy)
        # geometric error: the gradient's component along the epipolar direction
        ex, ey = jx / np.maximum(jn, 1e-12), jy / np.maximum(jn, 1e-12)
        gxs, gys = gx.ravel()[sel], gy.ravel()[sel]
        cosang = np.abs(gxs * ex + gys * ey) / np.maximum(mag.ravel()[sel], 1e-6)
        sigma_px = cfg.flow_px / np.maximum(cosang, 0.2)
        var = (sigma_px / np.maximum(jn, 1e-9)) ** 2
        ok = (
            np.isfinite(rho)
            & (zr > 0)
            & (rho > -3.0 * np.sqrt(var))
            & (resid < cfg.max_epipolar_px)
            & fb_ok
            & np.isfinite(var)
            & (xr >= 0)
            & (xr <= self.w - 1)
            & (yr >= 0)
            & (yr <= self.h - 1)
        )
        rho = np.maximum(rho[ok], 1e-3)
        return sel[ok], rho, var[ok]

    def _fuse(self, idx: np.ndarray, rho: np.ndarray, var: np.ndarray) -> None:
        R = self.rho.ravel()
        V = self.var.ravel()
        r0, v0 = R[idx].astype(float), V[idx].astype(float)
        prior = np.isfinite(r0)
        new_r = rho.copy()
        new_v = var.copy()
        pr = prior & (np.abs(rho - r0) <= self.cfg.outlier_sigma * np.sqrt(var + v0))
        s = v0[pr] + var[pr]
        new_r[pr] = (r0[pr] * var[pr] + rho[pr] * v0[pr]) / s
        new_v[pr] = v0[pr] * var[pr] / s
        conflict = prior & ~pr & (v0 < var)  # the prior is more certain: keep it
        new_r[conflict], new_v[conflict] = r0[conflict], v0[conflict]
        R[idx] = new_r
        V[idx] = new_v
        self.rho, self.var = R.reshape(self.h, self.w), V.reshape(self.h, self.w)

    def update(self, gray: np.ndarray, pose: CameraPose) -> np.ndarray:
        """Add the current frame; its z-depth map (h, w) float32, NaN where unknown."""
        cfg = self.cfg
        self._propagate(pose)
        ref = self._reference(pose)
        if ref is not None:
            self._fuse(*self._observe(gray, pose, ref))
        # forget what has become too uncertain to matter
        bad = ~(self.var < cfg.forget_var)
        self.rho[bad] = np.nan
        self.var[bad] = np.nan
        self.pose = pose
        self.refs.append(_Ref(gray, pose))
        if len(self.refs) > cfg.max_lookback:
            self.refs.pop(0)
        return self.depth()

    def depth(self) -> np.ndarray:
        cfg = self.cfg
        with np.errstate(invalid="ignore", divide="ignore"):
            conf = (np.sqrt(self.var) < cfg.max_rel_std * self.rho) & (
                self.rho > 1.0 / cfg.max_depth
            )
            return np.where(conf, 1.0 / self.rho, np.nan).astype(np.float32)
