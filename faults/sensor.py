"""Sensor faults ImageNet-C lacks: pixel and line defects, lens occlusion, channel faults.

Defect maps (which pixels are dead, where the dirt is) are drawn from ``rng`` by default, so
every frame gets a new map; a real sensor's defects are fixed, so for streams pass
``map_seed=<int>``: the map is then drawn from ``np.random.default_rng(map_seed)``, cached,
identical on every frame and independent of ``rng``.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import cv2
import numpy as np

from faults._sampling import Discrete1D
from faults.base import FaultSpec, Param, register

_MAP_SEED = Param("map_seed", "int", None, "seed of a fixed defect map (same on every frame); "
                  "None draws a new map from rng per frame", low=0, high=2**63 - 1, nullable=True)


def _map_rng(p: Mapping[str, Any], rng: np.random.Generator) -> np.random.Generator:
    return rng if p["map_seed"] is None else np.random.default_rng(int(p["map_seed"]))


@lru_cache(maxsize=64)
def _bernoulli(fraction: float) -> Discrete1D:
    return Discrete1D.build(np.array([0, 1]), np.array([1.0 - fraction, 1.0]))


def _pixel_indices(h: int, w: int, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Flat indices of the pixels hit, each independently with probability ``fraction``."""
    return np.flatnonzero(_bernoulli(fraction).sample(rng, (h, w)))


@lru_cache(maxsize=32)
def _fixed_pixel_indices(h: int, w: int, fraction: float, seed: int) -> np.ndarray:
    idx = _pixel_indices(h, w, fraction, np.random.default_rng(seed))
    idx.setflags(write=False)
    return idx


def _defect_indices(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                    ) -> tuple[np.ndarray, np.random.Generator]:
    h, w = image.shape[:2]
    f = float(p["fraction"])
    if p["map_seed"] is None:
        return _pixel_indices(h, w, f, rng), rng
    return _fixed_pixel_indices(h, w, f, int(p["map_seed"])), _map_rng(p, rng)


_FRACTIONS = (0.001, 0.003, 0.01, 0.03, 0.1)

# ---------------------------------------------------------------------------------------------


def dead_pixels(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    idx, _ = _defect_indices(image, p, rng)
    out = image.copy()
    out.reshape(image.shape[0] * image.shape[1], -1)[idx] = 0
    return out


register(FaultSpec(
    name="dead_pixels",
    family="sensor",
    fn=dead_pixels,
    summary="dead pixels: a random fraction of pixels reads 0 in every channel",
    params=(
        # Fraction of dead pixels: =LogU(0.001, 0.1) spans the severities.
        Param("fraction", "float", 0.01, "probability that a pixel is dead", low=0.0, high=1.0,
              sample=(0.001, 0.1), log=True),
        _MAP_SEED,
    ),
    severity=tuple({"fraction": f} for f in _FRACTIONS),
))

# ---------------------------------------------------------------------------------------------


def stuck_pixels(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                 ) -> np.ndarray:
    idx, map_rng = _defect_indices(image, p, rng)
    out = image.copy()
    flat = out.reshape(image.shape[0] * image.shape[1], -1)
    if p["mode"] == "white":
        flat[idx] = 255
    else:  # each stuck pixel holds its own random color
        flat[idx] = map_rng.integers(0, 256, (idx.size, flat.shape[1]), dtype=np.uint8)
    return out


register(FaultSpec(
    name="stuck_pixels",
    family="sensor",
    fn=stuck_pixels,
    summary="stuck (hot) pixels: a random fraction of pixels reads 255 (or a fixed random color)",
    params=(
        # Fraction of stuck pixels: =LogU(0.001, 0.1) spans the severities.
        Param("fraction", "float", 0.01, "probability that a pixel is stuck", low=0.0, high=1.0,
              sample=(0.001, 0.1), log=True),
        Param("mode", "str", "white", "'white': 255 in every channel; 'color': a random "
              "color per stuck pixel", choices=("white", "color")),
        _MAP_SEED,
    ),
    severity=tuple({"fraction": f} for f in _FRACTIONS),
))

# ---------------------------------------------------------------------------------------------


def dead_lines(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    h, w = image.shape[:2]
    r = _map_rng(p, rng)
    rows = r.choice(h, size=min(int(p["rows"]), h), replace=False)
    cols = r.choice(w, size=min(int(p["cols"]), w), replace=False)
    out = image.copy()
    out[rows] = p["value"]
    out[:, cols] = p["value"]
    return out


register(FaultSpec(
    name="dead_lines",
    family="sensor",
    fn=dead_lines,
    summary="dead rows and columns: whole sensor lines read a constant (0 = dead readout)",
    params=(
        # Dead rows =U{1..8}, dead columns =U{0..6} span the severities.
        Param("rows", "int", 2, "number of dead rows (clamped to the height)", low=0, high=4096,
              sample=(1, 8)),
        Param("cols", "int", 2, "number of dead columns (clamped to the width)", low=0,
              high=4096, sample=(0, 6)),
        Param("value", "int", 0, "value the dead lines read (0 dead, 255 saturated)", low=0,
              high=255),
        _MAP_SEED,
    ),
    severity=tuple({"rows": r, "cols": c} for r, c in ((1, 0), (1, 1), (2, 2), (4, 3), (8, 6))),
))

# ---------------------------------------------------------------------------------------------

_DIRT_RGB = (45, 38, 30)  # dark brown dirt
_MASK_SCALE = 0.25  # the blob mask is drawn and softened at quarter resolution


def _occlusion_mask(h: int, w: int, count: int, radius: float, rng: np.random.Generator
                    ) -> np.ndarray:
    """(H, W) float32 coverage in [0, 1]: soft-edged elliptical blobs."""
    sh, sw = max(1, round(h * _MASK_SCALE)), max(1, round(w * _MASK_SCALE))
    small = np.zeros((sh, sw), np.float32)
    # Blob i: center =U(frame), radius =radius*U(0.5, 1.5), aspect =U(0.5, 1), angle =U(0, 180).
    cx = rng.uniform(0, sw, count)
    cy = rng.uniform(0, sh, count)
    rad = radius * _MASK_SCALE * rng.uniform(0.5, 1.5, count)
    aspect = rng.uniform(0.5, 1.0, count)
    ang = rng.uniform(0.0, 180.0, count)
    for i in range(count):
        axes = (max(1, round(rad[i])), max(1, round(rad[i] * aspect[i])))
        cv2.ellipse(small, (round(cx[i]), round(cy[i])), axes, ang[i], 0, 360, 1.0, -1,
                    cv2.LINE_AA)
    soft = max(0.5, 0.3 * radius * _MASK_SCALE)  # out-of-focus dirt: soft edges
    soft_small = cv2.GaussianBlur(small, (0, 0), soft)
    return np.asarray(cv2.resize(soft_small, (w, h), interpolation=cv2.INTER_LINEAR))


@lru_cache(maxsize=8)
def _fixed_occlusion_mask(h: int, w: int, count: int, radius: float, seed: int) -> np.ndarray:
    m = _occlusion_mask(h, w, count, radius, np.random.default_rng(seed))
    m.setflags(write=False)
    return m


def lens_occlusion(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                   ) -> np.ndarray:
    h, w = image.shape[:2]
    count, radius, opacity = int(p["count"]), float(p["radius"]), float(p["opacity"])
    if p["map_seed"] is None:
        mask = _occlusion_mask(h, w, count, radius, rng)
    else:
        mask = _fixed_occlusion_mask(h, w, count, radius, int(p["map_seed"]))
    k = max(3, int(radius / 2) | 1)
    smeared = cv2.blur(image, (k, k))  # light scattered by a smudge
    dirt = np.empty_like(image)
    dirt[...] = _DIRT_RGB if image.ndim == 3 else int(np.mean(_DIRT_RGB))
    inside = cv2.addWeighted(dirt, opacity, smeared, 1.0 - opacity, 0.0)
    return cv2.blendLinear(image, inside, 1.0 - mask, mask)


register(FaultSpec(
    name="lens_occlusion",
    family="sensor",
    fn=lens_occlusion,
    summary="dirt/smudge on the lens: soft blobs, opaque dark dirt blended with a smear",
    params=(
        # Blobs: =U{1..6}, mean radius =U(40, 120) px, opacity =U(0.6, 0.9) span the severities.
        Param("count", "int", 3, "number of blobs", low=1, high=64, sample=(1, 6)),
        Param("radius", "float", 80.0, "mean blob radius [px]", low=2.0, high=1000.0,
              sample=(40.0, 120.0), pixels=True),
        Param("opacity", "float", 0.8, "0: translucent smudge (a local blur), 1: opaque dirt",
              low=0.0, high=1.0, sample=(0.6, 0.9)),
        _MAP_SEED,
    ),
    severity=tuple({"count": c, "radius": r, "opacity": o} for c, r, o in (
        (1, 40.0, 0.6), (2, 60.0, 0.7), (3, 80.0, 0.8), (4, 100.0, 0.85), (6, 120.0, 0.9))),
))

# ---------------------------------------------------------------------------------------------


@lru_cache(maxsize=64)
def _channel_lut(channel: int, gain: float) -> np.ndarray:
    lut = np.repeat(np.arange(256, dtype=np.float64)[:, None], 3, axis=1)
    lut[:, channel] *= gain
    return np.clip(np.floor(lut + 0.5), 0, 255).astype(np.uint8).reshape(256, 1, 3)


def channel_loss(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                 ) -> np.ndarray:
    return cv2.LUT(image, _channel_lut(int(p["channel"]), float(p["gain"])))


register(FaultSpec(
    name="channel_loss",
    family="sensor",
    fn=channel_loss,
    summary="color channel loss: one channel scaled by gain (0 = channel lost entirely)",
    params=(
        Param("channel", "int", 0, "channel lost: 0 red, 1 green, 2 blue", low=0, high=2,
              sample=(0, 2)),
        # Remaining gain of the channel: =U(0, 0.8) spans the severities.
        Param("gain", "float", 0.0, "gain of the faulty channel (1 = healthy)", low=0.0,
              high=1.0, sample=(0.0, 0.8)),
    ),
    severity=tuple({"gain": g} for g in (0.8, 0.6, 0.4, 0.2, 0.0)),
    random=False,
    color_only=True,
))

# ---------------------------------------------------------------------------------------------

_ORDERS = tuple("".join(o) for o in itertools.permutations("rgb"))


def channel_swap(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                 ) -> np.ndarray:
    order = p["order"]
    if order == "bgr":
        return cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    perm = ["rgb".index(c) for c in order]
    out = np.empty_like(image)
    cv2.mixChannels([image], [out], [x for i, src in enumerate(perm) for x in (src, i)])
    return out


register(FaultSpec(
    name="channel_swap",
    family="sensor",
    fn=channel_swap,
    summary="color channel swap: output channels in the given order (e.g. 'bgr': R and B swapped)",
    params=(
        Param("order", "str", "bgr", "source channel of output R, G, B ('rgb' = unchanged)",
              choices=_ORDERS, sample=("rbg", "grb", "bgr", "gbr", "brg")),
    ),
    # Discrete fault: severities 1-3 swap two channels, 4-5 rotate all three.
    severity=tuple({"order": o} for o in ("rbg", "grb", "bgr", "gbr", "brg")),
    random=False,
    color_only=True,
))
