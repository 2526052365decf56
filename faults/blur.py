"""Blur faults: the paper's box blur and ImageNet-C's defocus, motion, zoom, glass and Gaussian
blur.

Sizes are in pixels of the frame the fault is applied to; severities are for 480x640 frames
(ImageNet-C's values, defined on 224-pixel images, are scaled by 480/224 = 2.14). Borders use
OpenCV's default (BORDER_REFLECT_101) so ``blur`` equals ``cv2.blur`` byte for byte.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import cv2
import numpy as np

from faults._textures import streak_kernel
from faults.base import FaultSpec, Param, register

_SCALE_224 = 480.0 / 224.0  # ImageNet-C's 224-pixel sizes -> this project's 480x640 frames


def _px(v: float) -> float:
    """An ImageNet-C size [px of a 224 image] on a 480x640 frame, to 0.1 px."""
    return round(v * _SCALE_224, 1)

# ---------------------------------------------------------------------------------------------


def blur(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    k = int(p["k"])
    return cv2.blur(image, (k, k))


register(FaultSpec(
    name="blur",
    family="paper",
    fn=blur,
    summary="the paper's blur: K x K box filter (mean of the K x K neighbourhood), cv2.blur",
    params=(
        # Kernel size: =U{50..70} in the paper (pixels of the 480x640 frame).
        Param("k", "int", 60, "box kernel size K [px of the frame]; paper U{50..70}",
              low=1, high=255, sample=(50, 70), pixels=True),
    ),
    severity=tuple({"k": k} for k in (15, 30, 50, 60, 70)),  # 3-5 span the paper's range
    random=False,
))

# ---------------------------------------------------------------------------------------------


@lru_cache(maxsize=64)
def _gaussian_kernel(sigma: float) -> np.ndarray:
    size = max(3, int(round(sigma * 6 + 1)) | 1)  # OpenCV's choice for 8-bit images
    k = cv2.getGaussianKernel(size, sigma, cv2.CV_32F)
    k.setflags(write=False)
    return k


def gaussian_blur(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                  ) -> np.ndarray:
    # cv2.sepFilter2D with a float kernel: within 1 level of cv2.GaussianBlur (whose 8-bit
    # fixed-point path is about twice as slow for large sigma).
    k = _gaussian_kernel(float(p["sigma"]))
    return cv2.sepFilter2D(image, -1, k, k)


register(FaultSpec(
    name="gaussian_blur",
    family="blur",
    fn=gaussian_blur,
    summary="Gaussian blur with std sigma (separable kernel of about 6 sigma + 1 taps)",
    params=(
        # Std: =U(2.1, 12.9) px spans the severities (ImageNet-C [1, 2, 3, 4, 6] x 2.14).
        Param("sigma", "float", 6.0, "Gaussian std [px]", low=0.1, high=50.0, sample=(2.1, 12.9),
              pixels=True),
    ),
    severity=tuple({"sigma": _px(s)} for s in (1, 2, 3, 4, 6)),
    imagenet224=tuple({"sigma": float(s)} for s in (1, 2, 3, 4, 6)),
    random=False,
    cost_note="separable, cost grows with sigma: about 6 sigma + 1 taps per pass",
))

# ---------------------------------------------------------------------------------------------


@lru_cache(maxsize=32)
def _disk_kernel(radius: float, alias_sigma: float) -> np.ndarray:
    """Normalized disk (the defocus point spread), anti-aliased by a small Gaussian."""
    r = int(math.ceil(radius))
    y, x = np.mgrid[-r - 1 : r + 2, -r - 1 : r + 2]
    k = (x * x + y * y <= radius * radius).astype(np.float32)
    if alias_sigma > 0:
        k = cv2.GaussianBlur(k, (0, 0), alias_sigma)
    return k / k.sum()


def defocus_blur(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                 ) -> np.ndarray:
    k = _disk_kernel(float(p["radius"]), float(p["alias_sigma"]))
    return cv2.filter2D(image, -1, k)


register(FaultSpec(
    name="defocus_blur",
    family="blur",
    fn=defocus_blur,
    summary="defocus: convolution with a disk of the given radius (out-of-focus lens PSF)",
    params=(
        # Disk radius: =U(6.4, 21.4) px spans the severities (ImageNet-C [3, 4, 6, 8, 10] x 2.14).
        Param("radius", "float", 13.0, "disk radius [px]", low=0.5, high=64.0, sample=(6.4, 21.4),
              pixels=True),
        Param("alias_sigma", "float", 1.0, "Gaussian softening of the disk edge [px]",
              low=0.0, high=10.0),
    ),
    severity=tuple({"radius": _px(r)} for r in (3, 4, 6, 8, 10)),
    imagenet224=tuple({"radius": float(r), "alias_sigma": a}
                      for r, a in ((3, 0.1), (4, 0.5), (6, 0.5), (8, 0.5), (10, 0.5))),
    random=False,
    cost_note="a disk is not separable: cv2.filter2D runs a DFT convolution for kernels "
              "over 11x11 (cost nearly independent of radius)",
))

# ---------------------------------------------------------------------------------------------


# ImageNet-C's streaks (radius r, sigma) on 224 images: 2r + 1 taps, so length = 2r.
_MOTION_224 = ((20.0, 3.0), (30.0, 5.0), (30.0, 8.0), (30.0, 12.0), (40.0, 15.0))


def motion_blur(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                ) -> np.ndarray:
    angle = p["angle"]
    if angle is None:
        # Direction: =U(-45, 45) deg (ImageNet-C's range: mostly horizontal camera shake).
        angle = float(rng.uniform(-45.0, 45.0))
    length = float(p["length"])
    if length < 1.0:
        return image.copy()
    sigma = None if p["sigma"] is None else float(p["sigma"])
    k, anchor = streak_kernel(length, sigma, round(float(angle), 2))
    return cv2.filter2D(image, -1, k, anchor=anchor)


register(FaultSpec(
    name="motion_blur",
    family="blur",
    fn=motion_blur,
    summary="motion blur: a one-sided streak of the given length, Gaussian-weighted along it",
    params=(
        # Streak length: =U(43, 86) px spans the severities (ImageNet-C's 2r = 20-40 x 2.14).
        Param("length", "float", 64.3, "length of the motion streak [px]", low=0.0, high=256.0,
              sample=(42.9, 85.7), pixels=True),
        # Weight decay along the streak: =U(6.4, 32.1) px spans the severities.
        Param("sigma", "float", 17.1, "Gaussian std of the tap weights along the streak [px]; "
              "None: uniform weights (constant-velocity motion)", low=0.1, high=256.0,
              nullable=True, sample=(6.4, 32.1), pixels=True),
        # Direction: =U(-45, 45) deg when None (drawn from rng per frame).
        Param("angle", "float", None, "streak direction [deg, counter-clockwise from +x]; "
              "None draws U(-45, 45) per frame", low=-360.0, high=360.0, nullable=True),
    ),
    severity=tuple({"length": _px(n), "sigma": _px(g)} for n, g in _MOTION_224),
    imagenet224=tuple({"length": n, "sigma": g} for n, g in _MOTION_224),
    cost_note="a streak at an oblique angle is a non-separable 2-D kernel: DFT convolution "
              "(near-horizontal/vertical streaks take the fast direct path)",
))

# ---------------------------------------------------------------------------------------------


# ImageNet-C zooms np.arange(1, z_end, step) with (z_end, step) = (1.11, .01), (1.16, .01),
# (1.21, .02), (1.26, .02), (1.31, .03): 12, 16, 11, 13, 11 zooms ending at 1.11 (float
# arange includes it), 1.15, 1.20, 1.24, 1.30.
_ZOOM_224 = (1.11, 1.15, 1.20, 1.24, 1.30)
_ZOOM_STEPS_224 = (12, 16, 11, 13, 11)


def zoom_blur(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    h, w = image.shape[:2]
    n = int(p["steps"])
    z_max = float(p["max_zoom"])
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    # The frame itself plus n copies zoomed by linspace(1, max_zoom, n): the unzoomed frame
    # counts twice, as in ImageNet-C (its mean of x and the zooms starting at 1.0).
    acc = image.astype(np.uint16) * 2  # n + 1 <= 65 copies of <= 255 fit in 16 bits
    for z in np.linspace(1.0, z_max, n)[1:]:
        # Zoom z >= 1 about the center samples only inside the frame: no border is read.
        m = np.array([[z, 0.0, cx * (1 - z)], [0.0, z, cy * (1 - z)]], dtype=np.float64)
        np.add(acc, cv2.warpAffine(image, m, (w, h), flags=cv2.INTER_LINEAR), out=acc)
    return np.asarray(cv2.convertScaleAbs(acc, alpha=1.0 / (n + 1)))  # rounded mean


register(FaultSpec(
    name="zoom_blur",
    family="blur",
    fn=zoom_blur,
    summary="zoom blur: mean of the frame and copies zoomed about its center from 1 to max_zoom",
    params=(
        # Final zoom: =U(1.11, 1.3) spans the severities (ImageNet-C's last zooms).
        Param("max_zoom", "float", 1.2, "largest zoom factor of the average", low=1.0,
              high=3.0, sample=(1.11, 1.3)),
        Param("steps", "int", 8, "zooms averaged with the frame, from 1 to max_zoom "
              "(1 = none)", low=1, high=64),
    ),
    # ImageNet-C's last zooms; 8 steps on frames (one bilinear warp each), its own counts at
    # 224 px.
    severity=tuple({"max_zoom": z} for z in _ZOOM_224),
    imagenet224=tuple({"max_zoom": z, "steps": n} for z, n in zip(_ZOOM_224, _ZOOM_STEPS_224)),
    random=False,
    cost_note="one bilinear warp of the whole frame per step (8 steps by default)",
))

# ---------------------------------------------------------------------------------------------

# ImageNet-C's glass blur on 224 images: (sigma, max_delta, iterations).
_GLASS_224 = ((0.7, 1, 2), (0.9, 2, 1), (1.0, 2, 3), (1.1, 3, 2), (1.5, 4, 2))


def _chained_copy_sources(h: int, w: int, d: int, rng: np.random.Generator) -> np.ndarray:
    """Flat source index of every pixel after one pass of ImageNet-C's local shuffle.

    The pass visits rows ``h - d`` down to ``d + 1`` and, in each, columns ``w - d`` down to
    ``d + 1``; each visited pixel takes the current value of the pixel at offsets
    ``U{-d..d-1}`` (rows, columns). A source visited earlier in the pass (further down, or
    to the right in the same row) already holds its own source's value, so values travel
    along chains toward the top-left. Resolved here for all pixels at once by pointer
    jumping over the chains (each hop goes to a larger flat index, so chains end).
    """
    n = h * w
    src = np.arange(n, dtype=np.int64)
    rows, cols = np.arange(d + 1, h - d + 1), np.arange(d + 1, w - d + 1)
    if rows.size == 0 or cols.size == 0:
        return src
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    # Offsets of each visited pixel's source: =U{-d..d-1} rows and columns (ImageNet-C).
    off = rng.integers(-d, d, size=(2, *rr.shape))
    p = (rr * w + cc).ravel()
    q = ((rr + off[0]) * w + (cc + off[1])).ravel()
    visited = np.zeros(n, bool)
    visited[p] = True
    ans = src.copy()  # the flat index whose original value a resolved pixel takes
    ans[p] = q
    ptr = ans.copy()
    # A pixel whose source q > p was visited first takes q's result, not q's original.
    pending = np.zeros(n, bool)
    pending[p] = (q > p) & visited[q]
    while pending.any():
        idx = np.flatnonzero(pending)
        j = ptr[idx]
        done = ~pending[j]
        ans[idx[done]] = ans[j[done]]
        ptr[idx[~done]] = ptr[j[~done]]  # pointer doubling along the chain
        pending[idx[done]] = False
    return ans


def glass_blur(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
               ) -> np.ndarray:
    sigma, d = float(p["sigma"]), int(p["max_delta"])
    k = _gaussian_kernel(sigma)
    x = cv2.sepFilter2D(image, -1, k, k)
    h, w = x.shape[:2]
    if d > 0:
        flat = x.reshape(h * w, -1)
        for _ in range(int(p["iterations"])):
            flat = flat[_chained_copy_sources(h, w, d, rng)]
        x = flat.reshape(x.shape)
    return cv2.sepFilter2D(np.ascontiguousarray(x), -1, k, k)


register(FaultSpec(
    name="glass_blur",
    family="blur",
    fn=glass_blur,
    summary="glass blur: Gaussian blur, local random pixel shuffles, Gaussian blur again "
            "(a frosted-glass or rain-streaked window)",
    params=(
        # Blur std: =U(1.5, 3.2) px spans the severities (ImageNet-C's 0.7-1.5 x 2.14).
        Param("sigma", "float", 2.1, "Gaussian std of the two blurs [px]", low=0.1, high=50.0,
              sample=(1.5, 3.2), pixels=True),
        # Shuffle radius: =U{2..9} px spans the severities (ImageNet-C's 1-4 x 2.14).
        Param("max_delta", "int", 4, "each pixel takes a neighbour's value up to this far [px]",
              low=0, high=64, sample=(2, 9), pixels=True),
        Param("iterations", "int", 2, "number of shuffle passes", low=0, high=10,
              sample=(1, 3)),
    ),
    severity=tuple({"sigma": _px(s), "max_delta": int(round(d * _SCALE_224)), "iterations": n}
                   for s, d, n in _GLASS_224),
    imagenet224=tuple({"sigma": s, "max_delta": d, "iterations": n} for s, d, n in _GLASS_224),
    cost_note="per shuffle pass a gather through pointer-jumped chains (~5 rounds of "
              "fancy indexing over 307k pixels), plus two Gaussian blurs",
))
