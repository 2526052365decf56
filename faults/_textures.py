"""Procedural building blocks of the ImageNet-C-style faults: streak kernels, plasma fractals,
white-noise fields at a given grain size.

Everything is a pure function of its arguments and an ``np.random.Generator``; nothing is
downloaded or read from disk (ImageNet-C's frost photographs are replaced by
:func:`frost_texture`, built here from a plasma haze and drawn ice needles).
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np


@lru_cache(maxsize=64)
def streak_kernel(length: float, sigma: float | None, angle_deg: float
                  ) -> tuple[np.ndarray, tuple[int, int]]:
    """A one-sided motion streak: taps at distances 0, 1, .., floor(length) px along
    ``angle_deg`` (counter-clockwise from +x, image y pointing down), tap ``d`` weighted
    ``exp(-d^2 / (2 sigma^2))`` (``sigma=None``: uniform, a constant-velocity exposure) and
    placed on the pixel nearest to ``d * direction`` (ImageNet-C's integer shifts; halves
    round down), normalized to sum 1.

    Returns the kernel cropped to its support (near-axis streaks then take OpenCV's direct
    path instead of a DFT) and the anchor (x, y) for ``cv2.filter2D``: the output at ``p`` is
    the weighted mean of the input at ``p + d * direction``.
    """
    n = max(1, int(math.floor(length + 1e-9)))
    d = np.arange(n + 1, dtype=np.float64)
    w = np.ones_like(d) if sigma is None else np.exp(-(d * d) / (2.0 * sigma * sigma))
    a = math.radians(angle_deg)
    ox = np.ceil(d * math.cos(a) - 0.5).astype(np.int64)
    oy = np.ceil(-d * math.sin(a) - 0.5).astype(np.int64)
    x0, y0 = int(ox.min()), int(oy.min())
    k = np.zeros((int(oy.max()) - y0 + 1, int(ox.max()) - x0 + 1), np.float64)
    np.add.at(k, (oy - y0, ox - x0), w)
    out = np.ascontiguousarray(k / k.sum(), dtype=np.float32)
    out.setflags(write=False)
    return out, (-x0, -y0)


def plasma_fractal(rng: np.random.Generator, size: int, decay: float) -> np.ndarray:
    """A ``size x size`` (power of two) diamond-square heightmap in [0, 1], toroidal.

    Level k (square step then diamond step at step ``size / 2^k``) perturbs the midpoint
    means by ``U(-1, 1) * decay^(-2k)``: the amplitude falls by ``decay^2`` per octave, as
    ImageNet-C's "wibble decay" (its fog parameter) does.
    """
    if size < 2 or size & (size - 1):
        raise ValueError(f"plasma_fractal size must be a power of two >= 2, got {size}")
    a = np.zeros((size, size), np.float64)
    step, amp = size, 1.0
    gain = 1.0 / (decay * decay)
    while step >= 2:
        half = step // 2
        corners = a[0::step, 0::step]
        square = (corners + np.roll(corners, -1, 0) + np.roll(corners, -1, 1)
                  + np.roll(corners, (-1, -1), (0, 1)))
        a[half::step, half::step] = square / 4 + amp * rng.uniform(-1.0, 1.0, square.shape)
        centers = a[half::step, half::step]
        top = corners + np.roll(corners, -1, 1) + centers + np.roll(centers, 1, 0)
        a[0::step, half::step] = top / 4 + amp * rng.uniform(-1.0, 1.0, top.shape)
        left = corners + np.roll(corners, -1, 0) + centers + np.roll(centers, 1, 1)
        a[half::step, 0::step] = left / 4 + amp * rng.uniform(-1.0, 1.0, left.shape)
        step, amp = half, amp * gain
    a -= a.min()
    top_value = a.max()
    return a / top_value if top_value > 0 else a


def next_power_of_two(n: int) -> int:
    return 1 if n <= 1 else 1 << (int(n) - 1).bit_length()


def normal_field(rng: np.random.Generator, h: int, w: int, loc: float, scale: float,
                 grain: float) -> np.ndarray:
    """(h, w) float32 white normal noise N(loc, scale) whose cells are ``grain`` px wide.

    Drawn on a ``ceil(h / grain) x ceil(w / grain)`` grid and enlarged by bilinear
    interpolation about the center, so the statistics of a texture built from it (blob
    sizes, densities after a blur and a threshold) are the same in pixels of the grid at any
    frame size: ``grain=1`` at 224 px and ``grain=480/224`` on a 480x640 frame look alike.
    """
    gh, gw = max(1, math.ceil(h / grain)), max(1, math.ceil(w / grain))
    f = (loc + scale * rng.standard_normal((gh, gw))).astype(np.float32)
    if (gh, gw) == (h, w):
        return f
    return enlarge(f, h, w, grain)


def enlarge(field: np.ndarray, h: int, w: int, zoom: float) -> np.ndarray:
    """``field`` magnified ``zoom`` times about its center (bilinear), cropped to (h, w)."""
    gh, gw = field.shape[:2]
    cx_src, cy_src = (gw - 1) / 2.0, (gh - 1) / 2.0
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    m = np.array([[1.0 / zoom, 0.0, cx_src - cx / zoom],
                  [0.0, 1.0 / zoom, cy_src - cy / zoom]], np.float64)
    return cv2.warpAffine(field, m, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REFLECT_101)


# Mean RGB and spread (std, gray levels) of the five frost photographs ImageNet-C overlays
# (frost1-5; each enlarged 1.1x as it does on 224 images). Measured statistics, not pixels:
# a pane takes one of them so the frost fault darkens, tints and textures an image as much.
FROST_PANES: tuple[tuple[float, float, float, float], ...] = (
    (77.7, 149.1, 165.7, 20.0), (200.8, 205.4, 214.5, 21.9), (200.8, 205.4, 214.5, 21.9),
    (137.6, 152.8, 165.2, 28.7), (112.4, 123.4, 134.8, 42.7),
)


def frost_texture(rng: np.random.Generator, h: int, w: int, crystal_px: float) -> np.ndarray:
    """(h, w, 3) float32 RGB frost on a window pane, values 0-255.

    A plasma haze plus clumps of thin bright ice needles (anti-aliased lines, ``crystal_px``
    their typical length), drawn from ``rng``, normalized to the mean color and spread of
    one of :data:`FROST_PANES` (picked uniformly), so a frost fault of ImageNet-C's weights
    degrades an image as much as ImageNet-C's photographs do (docs/faults.md, "ImageNet-C").
    """
    # Pane statistics: one of the five photographs', uniformly.
    r_mean, g_mean, b_mean, spread = FROST_PANES[int(rng.integers(len(FROST_PANES)))]
    # Haze: a plasma on a 4x coarser grid, enlarged (it is smooth; 16x fewer values).
    hh, hw = max(1, math.ceil(h / 4)), max(1, math.ceil(w / 4))
    haze = plasma_fractal(rng, next_power_of_two(max(hh, hw)), 1.6)[:hh, :hw]
    haze = enlarge(haze.astype(np.float32), h, w, 4.0)
    haze = (haze - haze.mean()) / max(float(haze.std()), 1e-6)
    canvas = np.zeros((h, w), np.float32)
    shift = 4  # sub-pixel precision of cv2.line
    # Clumps: one per ~(1.2 crystal_px)^2 of the frame, each =U{4..10} needles with two
    # side branches each (dendrites).
    n_clumps = max(1, int(round(h * w / (1.2 * crystal_px) ** 2)))
    cx = rng.uniform(0, w, n_clumps)
    cy = rng.uniform(0, h, n_clumps)
    main = rng.uniform(0, math.pi, n_clumps)  # the clump's growth direction
    counts = rng.integers(4, 11, n_clumps)
    for i in range(n_clumps):
        k = int(counts[i])
        ang = main[i] + rng.normal(0.0, 0.5, k)  # needles fan out =N(main, 0.5 rad)
        length = crystal_px * rng.uniform(0.3, 1.2, k)
        bright = rng.uniform(0.15, 0.6, k)
        ox = cx[i] + rng.normal(0.0, 0.3 * crystal_px, k)
        oy = cy[i] + rng.normal(0.0, 0.3 * crystal_px, k)
        along = rng.uniform(-0.4, 0.4, (k, 2))  # branch roots along the needle
        side = rng.choice([-1.0, 1.0], (k, 2)) * rng.uniform(0.6, 1.0, (k, 2))  # [rad]
        for j in range(k):
            ux, uy = math.cos(ang[j]), math.sin(ang[j])
            hl = length[j] / 2
            pts = [(ox[j] - ux * hl, oy[j] - uy * hl, ox[j] + ux * hl, oy[j] + uy * hl)]
            for b in range(2):
                bx, by = ox[j] + ux * along[j, b] * length[j], oy[j] + uy * along[j, b] * length[j]
                ba = ang[j] + side[j, b]
                bl = 0.35 * length[j]
                pts.append((bx, by, bx + math.cos(ba) * bl, by + math.sin(ba) * bl))
            for x0, y0, x1, y1 in pts:
                cv2.line(canvas, (round(x0 * 16), round(y0 * 16)), (round(x1 * 16), round(y1 * 16)),
                         float(bright[j]), 1, cv2.LINE_AA, shift)
    ice = 1.0 - np.exp(-1.5 * canvas)  # overlapping needles saturate to white
    ice = cv2.GaussianBlur(ice, (0, 0), max(0.4, 0.015 * crystal_px))
    ice = (ice - ice.mean()) / max(float(ice.std()), 1e-6)
    pattern = 0.5 * haze + 0.87 * ice  # unit variance (the two are nearly independent)
    mean = np.array([r_mean, g_mean, b_mean], np.float32)
    return np.clip(mean + spread * pattern[..., None], 0.0, 255.0).astype(np.float32)
