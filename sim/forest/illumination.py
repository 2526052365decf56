"""Camera effects MuJoCo does not render, as image post-processing.

Order follows the light: rotational motion blur during the exposure, optical glare (bloom
around the projected sun and veiling glare, scaled by how much of the sun is visible),
scene irradiance scale (low light) and exposure gain, clipping at the sensor's full well,
shot and read noise, the digital gain that restores the brightness of a dark image (and
amplifies its noise), and 8-bit quantization. Pure functions of (image, parameters,
``np.random.Generator``).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from sim.forest.camera import CameraPose
from sim.forest.config import IlluminationConfig


def sun_pixel(pose: CameraPose, K: np.ndarray, to_sun: np.ndarray) -> np.ndarray | None:
    """Pixel (u, v) where the sun direction ``to_sun`` (world) projects, None behind."""
    d = pose.R.T @ np.asarray(to_sun, float)
    if d[2] <= 1e-3:
        return None
    uvw = K @ d
    return uvw[:2] / uvw[2]


def sun_visibility(depth: np.ndarray, px: np.ndarray | None, far: float, radius: int) -> float:
    """Fraction of sky (depth at the far plane) in a window around the sun pixel, 0..1.

    A sun outside the image is judged from the window's part inside the image; a sun more
    than a window outside contributes nothing.
    """
    if px is None:
        return 0.0
    h, w = depth.shape
    u, v = int(round(px[0])), int(round(px[1]))
    u0, u1 = max(u - radius, 0), min(u + radius + 1, w)
    v0, v1 = max(v - radius, 0), min(v + radius + 1, h)
    if u0 >= u1 or v0 >= v1:
        return 0.0
    win = depth[v0:v1, u0:u1]
    return float(np.mean(win >= 0.98 * far))


def motion_blur(img: np.ndarray, motion_px: tuple[float, float]) -> np.ndarray:
    """Blur along the image motion (du, dv) [px] travelled during the exposure."""
    du, dv = motion_px
    length = math.hypot(du, dv)
    if length < 1.5:
        return img
    n = int(math.ceil(length)) | 1
    k = np.zeros((n, n), np.float32)
    c = n // 2
    for s in np.linspace(-0.5, 0.5, 2 * n):
        k[int(round(c + s * dv)), int(round(c + s * du))] = 1.0
    return cv2.filter2D(img, -1, k / k.sum(), borderType=cv2.BORDER_REFLECT)


def apply_illumination(
    rgb: np.ndarray,
    cfg: IlluminationConfig,
    rng: np.random.Generator,
    *,
    sun_px: np.ndarray | None = None,
    sun_visible: float = 0.0,
    motion_px: tuple[float, float] = (0.0, 0.0),
    irradiance: np.ndarray | None = None,
    auto_gain: float = 1.0,
) -> np.ndarray:
    """The camera's image (h, w, 3) uint8 of the rendered radiance ``rgb`` (h, w, 3) uint8.

    ``irradiance`` (h, w): the scene's light at each pixel relative to the configured light
    (dark stands, :class:`StandLight`), before the lens's glare; ``auto_gain`` the
    digital gain the auto exposure adds for a dark view (it amplifies the noise too)."""
    x = rgb.astype(np.float32)
    if irradiance is not None:
        x *= irradiance[..., None].astype(np.float32)
    x = motion_blur(x, motion_px)
    h, w = x.shape[:2]
    if sun_px is not None and (cfg.bloom > 0 or cfg.veil > 0):
        # Bloom needs the sun itself in sight; veiling glare (light scattered in the lens)
        # needs only the sun near the view, falling off with its distance from the centre.
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = (xx - sun_px[0]) ** 2 + (yy - sun_px[1]) ** 2
        s = cfg.bloom_radius * w
        off = math.hypot(sun_px[0] - w / 2.0, sun_px[1] - h / 2.0) / w
        veil = cfg.veil * max(0.0, 1.0 - off) * (0.5 + 0.5 * np.exp(-r2 / (8 * s * s)))
        glare = cfg.bloom * sun_visible * np.exp(-r2 / (2 * s * s)) + veil
        x += 255.0 * glare[..., None]
    signal = np.clip(x * (cfg.light_scale * cfg.gain), 0.0, 255.0)  # full well
    noise = rng.standard_normal(signal.shape, dtype=np.float32)  # sensor noise =N(0, 1)
    sigma = np.sqrt(cfg.read_noise**2 + (cfg.shot_noise**2) * signal)
    y = (signal + sigma * noise) * (auto_gain / max(cfg.light_scale, 1e-6))  # digital gain
    return np.clip(np.rint(y), 0, 255).astype(np.uint8)


def reads_depth(cfg: IlluminationConfig, dark_stands: bool) -> bool:
    """Whether a frame's illumination reads the true depth: glare (how much of the sun is
    in view) and dark stands (where their light falls)."""
    return cfg.bloom > 0 or cfg.veil > 0 or dark_stands


class StandLight:
    """The light at each pixel of a view into dark stands, and the auto exposure's gain.

    A world point inside a stand (``stands`` (k, 3): x, y, radius [m]) gets ``scale`` of the
    light, blended geometrically over ``edge`` [m] across the stand's rim; the sky keeps it
    all. The blend is rasterized once on a ``res`` [m] grid over the stands (a frame then
    back-projects its pixels and looks them up: ~6 ms at 320x240 instead of ~80 ms for
    every pixel against every stand)."""

    def __init__(self, stands: np.ndarray, scale: float, edge: float = 1.0,
                 res: float = 0.05) -> None:
        self.scale = float(scale)
        self.res = float(res)
        st = np.asarray(stands, float).reshape(-1, 3)
        pad = edge  # the blend reaches this far outside a stand
        if len(st):
            self.lo = st[:, :2].min(0) - st[:, 2].max() - pad
            hi = st[:, :2].max(0) + st[:, 2].max() + pad
        else:
            self.lo, hi = np.zeros(2), np.full(2, res)
        nx, ny = (np.ceil((hi - self.lo) / res).astype(int) + 1)
        self.light = np.ones((nx, ny), np.float32)  # the irradiance scale on the grid
        for x, y, r in st:
            i0, j0 = np.floor((np.array([x, y]) - r - pad - self.lo) / res).astype(int)
            i1, j1 = np.ceil((np.array([x, y]) + r + pad - self.lo) / res).astype(int) + 1
            gx = self.lo[0] + res * np.arange(i0, i1)
            gy = self.lo[1] + res * np.arange(j0, j1)
            d = np.hypot(gx[:, None] - x, gy[None, :] - y)
            w = np.clip((r - d) / edge + 0.5, 0.0, 1.0)  # how far inside, 0..1
            lit = np.exp(w * math.log(self.scale)).astype(np.float32)
            np.minimum(self.light[i0:i1, j0:j1], lit, out=self.light[i0:i1, j0:j1])

    def at(self, xy: np.ndarray) -> np.ndarray:
        """(n,) float32 irradiance scale at the world points ``xy`` (n, 2) [m]."""
        ij = np.rint((np.asarray(xy, np.float32) - self.lo) / self.res).astype(np.int64)
        ok = ((ij >= 0) & (ij < np.array(self.light.shape))).all(1)
        out = np.ones(len(ij), np.float32)
        out[ok] = self.light[ij[ok, 0], ij[ok, 1]]
        return out

    def __call__(self, depth: np.ndarray, pose: CameraPose, K: np.ndarray, far: float
                 ) -> tuple[np.ndarray, float]:
        """(irradiance (h, w) float32, gain) of the view with true z-``depth`` from ``pose``.

        The auto exposure meters the average light of the view below the sky (the sky
        saturates either way), gain = 1 / its mean irradiance: 1 for a view in the light, up
        to 1 / ``scale`` for one that sees nothing but a stand (its noise amplified as in
        low light; lit parts clip)."""
        h, w = depth.shape
        z = depth.ravel()
        ground = z < 0.98 * far
        irr = np.ones(h * w, np.float32)
        if ground.any():
            idx = np.flatnonzero(ground)
            uv1 = np.stack([idx % w, idx // w, np.ones(len(idx))], 1).astype(np.float32)
            M = (pose.R @ np.linalg.inv(K))[:2].astype(np.float32)  # pixel -> world xy ray
            xy = (uv1 @ M.T) * z[idx, None] + pose.t[:2].astype(np.float32)
            irr[idx] = self.at(xy)
            metered = float(irr[idx].mean())
        else:
            metered = 1.0
        return irr.reshape(h, w), float(1.0 / max(metered, self.scale))
