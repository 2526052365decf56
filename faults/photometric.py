"""Photometric faults: brightness, over- and under-exposure, contrast, saturation, vignetting.

Tone changes are per-value lookup tables (``cv2.LUT``), cached per parameter value. Exposure
is modeled in linear light: the sRGB frame is linearized, scaled by ``2^stops`` and re-encoded
(highlights clip at 255, as a sensor saturates). ``brightness`` and ``saturate`` act in HSV as
ImageNet-C's do: brightness raises the value V = max(R, G, B) keeping hue and saturation (a
red cube stays red), saturate scales the saturation keeping hue and value.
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
def _offset_lut(delta: float) -> np.ndarray:
    return _to_lut(_V + delta)


def _to_uint8(x: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


@lru_cache(maxsize=16)
def _value_gain_lut(delta: float) -> np.ndarray:
    """(256 * 256,) uint8: channel c of a pixel of value V -> round(c * V' / V), V' = V + delta
    clipped; V = 0 (black, hue and saturation 0) -> V'. Indexed by V * 256 + c."""
    v = np.arange(256, dtype=np.float64)[:, None]
    c = np.arange(256, dtype=np.float64)[None, :]
    v_new = np.clip(v + delta, 0.0, 255.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(v > 0, c * v_new / v, v_new)
    lut = np.clip(np.rint(out), 0, 255).astype(np.uint8).reshape(-1)
    lut.setflags(write=False)
    return lut


def brightness(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    delta = float(p["delta"])
    if image.ndim == 2:
        return cv2.LUT(image, _offset_lut(delta))
    # Same hue and saturation, value V + delta: every channel scales by V'/V (a 2-D table).
    chans = [np.asarray(c, dtype=np.uint8) for c in cv2.split(image)]
    row = np.asarray(cv2.max(cv2.max(chans[0], chans[1]), chans[2])).astype(np.uint16) << 8
    lut = _value_gain_lut(delta)
    return np.asarray(cv2.merge([lut[row | c] for c in chans]))


register(FaultSpec(
    name="brightness",
    family="photometric",
    fn=brightness,
    summary="brightness: HSV value raised by delta (clipped), hue and saturation kept",
    params=(
        # Offset: =U(25.5, 127.5) spans the severities (ImageNet-C's +0.1-0.5 of full scale).
        Param("delta", "float", 76.5, "offset added to the HSV value max(R, G, B) "
              "[intensity units]", low=-255.0, high=255.0, sample=(25.5, 127.5)),
    ),
    severity=tuple({"delta": round(c * 255.0, 1)} for c in (0.1, 0.2, 0.3, 0.4, 0.5)),
    imagenet224=tuple({"delta": round(c * 255.0, 1)} for c in (0.1, 0.2, 0.3, 0.4, 0.5)),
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
    f = float(p["factor"])
    if image.ndim == 2:
        mean = float(cv2.mean(image)[0])
        return cv2.LUT(image, _to_lut((_V - mean) * f + mean))
    # One mean per channel (ImageNet-C): each channel is pulled toward its own mean.
    means = cv2.mean(image)[:3]
    lut = np.stack([_to_lut((_V - m) * f + m) for m in means], axis=-1)  # (256, 3)
    return cv2.LUT(image, np.ascontiguousarray(lut[None]))


register(FaultSpec(
    name="contrast",
    family="photometric",
    fn=contrast,
    summary="contrast: each channel pulled toward its mean over the frame, "
            "(v - mean_c) * factor + mean_c",
    params=(
        # Contrast factor: =U(0.05, 0.4) spans the severities (ImageNet-C); > 1 increases it.
        Param("factor", "float", 0.2, "contrast factor (1 = unchanged, 0 = flat gray)",
              low=0.0, high=10.0, sample=(0.05, 0.4)),
    ),
    severity=tuple({"factor": c} for c in (0.4, 0.3, 0.2, 0.1, 0.05)),
    imagenet224=tuple({"factor": c} for c in (0.4, 0.3, 0.2, 0.1, 0.05)),
    random=False,
))

# ---------------------------------------------------------------------------------------------

_SATURATE_224 = ((0.3, 0.0), (0.1, 0.0), (2.0, 0.0), (5.0, 0.1), (20.0, 0.2))


@lru_cache(maxsize=16)
def _saturation_ratio(gain: float, offset: float) -> np.ndarray:
    """(256, 256) float32 S'/S for a pixel of value V (row) and minimum m (column)."""
    v = np.arange(256, dtype=np.float64)[:, None]
    m = np.arange(256, dtype=np.float64)[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(v > 0, (v - m) / v, 0.0)
        ratio = np.where(s > 0, np.clip(s * gain + offset, 0.0, 1.0) / s, 0.0)
    out = ratio.astype(np.float32)
    out.setflags(write=False)
    return out


def saturate(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    gain, offset = float(p["gain"]), float(p["offset"])
    chans = [np.asarray(c, dtype=np.uint8) for c in cv2.split(image)]
    v8 = np.asarray(cv2.max(cv2.max(chans[0], chans[1]), chans[2]))
    m8 = np.asarray(cv2.min(cv2.min(chans[0], chans[1]), chans[2]), dtype=np.uint8)
    ratio = _saturation_ratio(gain, offset).reshape(-1)[(v8.astype(np.intp) << 8) | m8]
    v = v8.astype(np.float32)
    # Same hue and value: each channel's distance below V scales by S'/S.
    out = cv2.merge([v - (v - c.astype(np.float32)) * ratio for c in chans])
    s_gray = min(1.0, max(0.0, offset))
    gray = v8 == m8
    if s_gray > 0 and gray.any():
        # Gray pixels (S = 0) have hue 0 (red) by the HSV convention, so an offset tints them
        # red: R = V, G = B = V (1 - S'), as ImageNet-C's saturate does.
        vg = v8[gray].astype(np.float32)
        out[gray] = np.stack([vg, vg * (1 - s_gray), vg * (1 - s_gray)], axis=-1)
    return _to_uint8(out)


register(FaultSpec(
    name="saturate",
    family="photometric",
    fn=saturate,
    summary="saturation change: HSV saturation -> clip(S * gain + offset), hue and value kept",
    params=(
        # Saturation gain: =LogU(0.1, 20) spans the severities (ImageNet-C; < 1 washes out).
        Param("gain", "float", 2.0, "factor on the HSV saturation (1 = unchanged, 0 = gray)",
              low=0.0, high=100.0, sample=(0.1, 20.0), log=True),
        Param("offset", "float", 0.0, "added to the saturation after the gain (tints gray "
              "pixels red, hue 0)", low=-1.0, high=1.0),
    ),
    severity=tuple({"gain": g, "offset": o} for g, o in _SATURATE_224),
    imagenet224=tuple({"gain": g, "offset": o} for g, o in _SATURATE_224),
    random=False,
    color_only=True,
    cost_note="float math per channel value, V - (V - c) S'/S, after a table lookup of "
              "S'/S by (V, min)",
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
