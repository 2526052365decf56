"""Blur faults: the paper's box blur and ImageNet-C's defocus, motion, zoom and Gaussian blur.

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

from faults.base import FaultSpec, Param, register

_SCALE_224 = 480.0 / 224.0  # ImageNet-C's 224-pixel sizes -> this project's 480x640 frames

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
              low=1, high=255, sample=(50, 70)),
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
        Param("sigma", "float", 6.0, "Gaussian std [px]", low=0.1, high=50.0, sample=(2.1, 12.9)),
    ),
    severity=tuple({"sigma": round(s * _SCALE_224, 1)} for s in (1, 2, 3, 4, 6)),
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
        Param("radius", "float", 13.0, "disk radius [px]", low=0.5, high=64.0, sample=(6.4, 21.4)),
        Param("alias_sigma", "float", 1.0, "Gaussian softening of the disk edge [px]",
              low=0.0, high=10.0),
    ),
    severity=tuple({"radius": round(r * _SCALE_224, 1)} for r in (3, 4, 6, 8, 10)),
    random=False,
    cost_note="a disk is not separable: cv2.filter2D runs a DFT convolution for kernels "
              "over 11x11 (cost nearly independent of radius)",
))

# ---------------------------------------------------------------------------------------------


@lru_cache(maxsize=64)
def _line_kernel(length: float, angle_deg: float) -> tuple[np.ndarray, tuple[int, int]]:
    """Normalized anti-aliased line of ``length`` px through the anchor at ``angle_deg``.

    Returns the kernel cropped to its nonzero rows/columns (a near-horizontal or vertical
    streak then takes OpenCV's fast direct path instead of a DFT) and its anchor (x, y).
    """
    half = length / 2.0
    r = int(math.ceil(half)) + 1
    size = 2 * r + 1
    shift = 4  # sub-pixel precision of cv2.line: 1/16 px
    k = np.zeros((size, size), np.float32)
    a = math.radians(angle_deg)
    dx, dy = half * math.cos(a), -half * math.sin(a)  # image y points down
    c = float(r)
    p0 = (round((c - dx) * 16), round((c - dy) * 16))
    p1 = (round((c + dx) * 16), round((c + dy) * 16))
    cv2.line(k, p0, p1, 1.0, 1, cv2.LINE_AA, shift)
    k[r, r] = max(float(k[r, r]), 1e-6)  # the anchor is always in the support
    ys, xs = np.nonzero(k)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    k = np.ascontiguousarray(k[y0:y1, x0:x1])
    k /= k.sum()
    k.setflags(write=False)
    return k, (int(r - x0), int(r - y0))


def motion_blur(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                ) -> np.ndarray:
    angle = p["angle"]
    if angle is None:
        angle = float(rng.uniform(0.0, 180.0))
    length = float(p["length"])
    if length <= 1.0:
        return image.copy()
    k, anchor = _line_kernel(length, round(float(angle), 2))
    return cv2.filter2D(image, -1, k, anchor=anchor)


register(FaultSpec(
    name="motion_blur",
    family="blur",
    fn=motion_blur,
    summary="linear motion blur: uniform average along a line of the given length and angle",
    params=(
        # Blur length: =U(10, 50) px spans the severities.
        Param("length", "float", 30.0, "length of the motion streak [px]", low=1.0, high=128.0,
              sample=(10.0, 50.0)),
        # Direction: =U(0, 180) deg when None (drawn from rng per frame).
        Param("angle", "float", None, "streak direction [deg, counter-clockwise from +x]; "
              "None draws U(0, 180) per frame", low=-360.0, high=360.0, nullable=True),
    ),
    severity=tuple({"length": float(n)} for n in (10, 20, 30, 40, 50)),
    cost_note="a line at an oblique angle is a non-separable 2-D kernel: DFT convolution "
              "(near-horizontal/vertical streaks take the fast direct path)",
))

# ---------------------------------------------------------------------------------------------


def zoom_blur(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    h, w = image.shape[:2]
    n = int(p["steps"])
    z_max = float(p["max_zoom"])
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    acc = image.astype(np.uint16)  # n <= 64 copies of <= 255 fit in 16 bits
    for z in np.linspace(1.0, z_max, n)[1:]:
        # Zoom z >= 1 about the center samples only inside the frame: no border is read.
        m = np.array([[z, 0.0, cx * (1 - z)], [0.0, z, cy * (1 - z)]], dtype=np.float64)
        np.add(acc, cv2.warpAffine(image, m, (w, h), flags=cv2.INTER_LINEAR), out=acc)
    return np.asarray(cv2.convertScaleAbs(acc, alpha=1.0 / n))  # rounded mean


register(FaultSpec(
    name="zoom_blur",
    family="blur",
    fn=zoom_blur,
    summary="zoom blur: mean of the frame zoomed about its center from 1 to max_zoom",
    params=(
        # Final zoom: =U(1.1, 1.34) spans the severities (ImageNet-C's 1.11-1.31).
        Param("max_zoom", "float", 1.22, "largest zoom factor of the average", low=1.0,
              high=3.0, sample=(1.1, 1.34)),
        Param("steps", "int", 8, "number of zoomed copies averaged (1 = none)", low=1, high=64),
    ),
    severity=tuple({"max_zoom": z} for z in (1.10, 1.16, 1.22, 1.28, 1.34)),
    random=False,
    cost_note="one bilinear warp of the whole frame per step (8 steps by default)",
))
