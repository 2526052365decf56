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
) -> np.ndarray:
    """The camera's image (h, w, 3) uint8 of the rendered radiance ``rgb`` (h, w, 3) uint8."""
    x = rgb.astype(np.float32)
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
    y = (signal + sigma * noise) / max(cfg.light_scale, 1e-6)  # digital gain restores light
    return np.clip(np.rint(y), 0, 255).astype(np.uint8)
