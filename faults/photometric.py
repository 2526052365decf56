"""Photometric faults: brightness, over- and under-exposure, contrast, vignetting.

Tone changes are per-value lookup tables (``cv2.LUT``), cached per parameter value. Exposure
is modeled in linear light: the sRGB frame is linearized, scaled by ``2^stops`` and re-encoded
(highlights clip at 255, as a sensor saturates).
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import cv2
import numpy as np

from faults.base import FaultSpec, Param, register

_V = np.arange(256, dtype=np.float64)


def _to_lut(values: np.ndarray) -> np.ndarray:
    return np.clip(np.floor(values + 0.5), 0, 255).astype(np.uint8)


def _srgb_to_linear(v: np.ndarray) -> np.ndarray:
    c = v / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _linear_to_srgb(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    c = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return c * 255.0


# ---------------------------------------------------------------------------------------------


@lru_cache(maxsize=64)
def _offset_lut(delta: int) -> np.ndarray:
    return _to_lut(_V + delta)


def brightness(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    return cv2.LUT(image, _offset_lut(int(p["delta"])))


register(FaultSpec(
    name="brightness",
    family="photometric",
    fn=brightness,
    summary="brightness offset: delta added to every channel value, clipped to [0, 255]",
    params=(
        # Offset: =U(25, 128) spans the severities (ImageNet-C's +0.1-0.5 of full scale).
        Param("delta", "int", 76, "offset added to every value [intensity units]",
              low=-255, high=255, sample=(25, 128)),
    ),
    severity=tuple({"delta": d} for d in (25, 51, 76, 102, 128)),
    random=False,
))

# ---------------------------------------------------------------------------------------------


@lru_cache(maxsize=64)
def _exposure_lut(stops: float) -> np.ndarray:
    return _to_lut(_linear_to_srgb(_srgb_to_linear(_V) * 2.0**stops))


def over_exposure(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                  ) -> np.ndarray:
    return cv2.LUT(image, _exposure_lut(float(p["stops"])))


def under_exposure(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                   ) -> np.ndarray:
    return cv2.LUT(image, _exposure_lut(-float(p["stops"])))


register(FaultSpec(
    name="over_exposure",
    family="photometric",
    fn=over_exposure,
    summary="over-exposure: linear light x 2^stops, re-encoded to sRGB; highlights clip",
    params=(
        # Exposure error: =U(0.5, 3) stops spans the severities.
        Param("stops", "float", 1.5, "over-exposure [EV stops]", low=0.0, high=10.0,
              sample=(0.5, 3.0)),
    ),
    severity=tuple({"stops": s} for s in (0.5, 1.0, 1.5, 2.0, 3.0)),
    random=False,
))

register(FaultSpec(
    name="under_exposure",
    family="photometric",
    fn=under_exposure,
    summary="under-exposure: linear light x 2^-stops, re-encoded to sRGB (dark, crushed)",
    params=(
        # Exposure error: =U(1, 5) stops spans the severities.
        Param("stops", "float", 3.0, "under-exposure [EV stops]", low=0.0, high=10.0,
              sample=(1.0, 5.0)),
    ),
    severity=tuple({"stops": s} for s in (1.0, 2.0, 3.0, 4.0, 5.0)),
    random=False,
))

# ---------------------------------------------------------------------------------------------


def contrast(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    mean = float(np.mean(cv2.mean(image)[: (1 if image.ndim == 2 else 3)]))
    lut = _to_lut((_V - mean) * float(p["factor"]) + mean)
    return cv2.LUT(image, lut)


register(FaultSpec(
    name="contrast",
    family="photometric",
    fn=contrast,
    summary="contrast: values pulled toward the frame's mean, (v - mean) * factor + mean",
    params=(
        # Contrast factor: =U(0.05, 0.4) spans the severities (ImageNet-C); > 1 increases it.
        Param("factor", "float", 0.2, "contrast factor (1 = unchanged, 0 = flat gray)",
              low=0.0, high=10.0, sample=(0.05, 0.4)),
    ),
    severity=tuple({"factor": c} for c in (0.4, 0.3, 0.2, 0.1, 0.05)),
    random=False,
))

# ---------------------------------------------------------------------------------------------


@lru_cache(maxsize=4)  # 3.7 MB each at 480x640x3
def _vignette_gain(h: int, w: int, channels: int, strength: float, power: float) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    cy, cx = (h - 1) / 2.0, (w - 1) / 2.0
    r = np.hypot((x - cx), (y - cy)) / np.hypot(cx, cy) if (h > 1 or w > 1) else np.zeros((h, w))
    gain = (1.0 - strength * np.power(r, power)).astype(np.float32)
    if channels > 1:
        gain = np.repeat(gain[:, :, None], channels, axis=2)
    gain.setflags(write=False)
    return gain


def vignetting(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    h, w = image.shape[:2]
    c = 1 if image.ndim == 2 else image.shape[2]
    gain = _vignette_gain(h, w, c, float(p["strength"]), float(p["power"]))
    return cv2.multiply(image, gain, dtype=cv2.CV_8U)


register(FaultSpec(
    name="vignetting",
    family="photometric",
    fn=vignetting,
    summary="vignetting: radial gain 1 - strength * (r / r_corner)^power, darkest at corners",
    params=(
        # Light lost at the corners: =U(0.2, 0.95) spans the severities.
        Param("strength", "float", 0.6, "fraction of light lost at the corners", low=0.0,
              high=1.0, sample=(0.2, 0.95)),
        Param("power", "float", 2.0, "falloff exponent (2 ~ natural cos^4 vignetting)",
              low=0.5, high=8.0),
    ),
    severity=tuple({"strength": s} for s in (0.2, 0.4, 0.6, 0.8, 0.95)),
    random=False,
))
