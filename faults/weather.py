"""Weather and lens-contamination faults: ImageNet-C's fog, frost, snow and spatter.

Each is ImageNet-C's published construction implemented here with OpenCV and numpy, every
random draw from the ``rng`` passed in, nothing read from disk: frost uses a procedural
texture (:func:`faults._textures.frost_texture`) instead of ImageNet-C's photographs.

Random textures are built on a grid of ``grain`` px cells with ImageNet-C's constants in
cells, then enlarged to the frame: ``grain=1`` is ImageNet-C on a 224x224 image, and
``grain=480/224`` (the frame tables) gives a 480x640 frame the same texture relative to its
size. Values are computed in float on [0, 1] as ImageNet-C does and rounded to uint8.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import cv2
import numpy as np

from faults._textures import (
    enlarge,
    frost_texture,
    next_power_of_two,
    normal_field,
    plasma_fractal,
    streak_kernel,
)
from faults.base import FaultSpec, Param, register

_SCALE_224 = 480.0 / 224.0
_GRAIN = round(_SCALE_224, 4)  # texture cell size on 480x640 frames [px]


def _px(v: float) -> float:
    return round(v * _SCALE_224, 1)


def _grain_param(default: float = _GRAIN) -> Param:
    return Param("grain", "float", default, "texture cell size [px]: 1 = ImageNet-C on 224 "
                 "px images, 2.14 = the same look on 480x640 frames", low=0.25, high=16.0,
                 pixels=True)


def _to_uint8(x: np.ndarray) -> np.ndarray:
    """[0, 1] float -> uint8, rounded."""
    return np.clip(np.rint(x * 255.0), 0, 255).astype(np.uint8)


def _gray(x: np.ndarray) -> np.ndarray:
    return x if x.ndim == 2 else cv2.cvtColor(x, cv2.COLOR_RGB2GRAY)


def _cells(h: int, w: int, grain: float) -> tuple[int, int]:
    return max(1, math.ceil(h / grain)), max(1, math.ceil(w / grain))


def _blur(x: np.ndarray, sigma: float, border: int = cv2.BORDER_REPLICATE) -> np.ndarray:
    if sigma <= 0:
        return x
    r = max(1, int(math.ceil(4.0 * sigma)))  # truncate at 4 sigma
    return cv2.GaussianBlur(x, (2 * r + 1, 2 * r + 1), sigma, borderType=border)


# ---------------------------------------------------------------------------------------------
# fog

_FOG_224 = ((1.5, 2.0), (2.0, 2.0), (2.5, 1.7), (2.5, 1.5), (3.0, 1.4))


def fog(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    strength, decay, grain = float(p["strength"]), float(p["decay"]), float(p["grain"])
    h, w = image.shape[:2]
    gh, gw = _cells(h, w, grain)
    size = next_power_of_two(max(gh, gw))
    haze: np.ndarray = plasma_fractal(rng, size, decay)[:gh, :gw].astype(np.float32)
    if (gh, gw) != (h, w):
        haze = enlarge(haze, h, w, grain) if grain > 1 else np.asarray(cv2.resize(
            haze, (w, h), interpolation=cv2.INTER_LINEAR))
    x = image.astype(np.float32) / 255.0
    top = float(x.max())
    # out = (x + strength * haze) * max / (max + strength): a bright haze that keeps the
    # image's maximum, lowering its contrast (ImageNet-C's fog).
    x += strength * (haze if x.ndim == 2 else haze[..., None])
    return _to_uint8(x * (top / (top + strength)))


register(FaultSpec(
    name="fog",
    family="weather",
    fn=fog,
    summary="fog: a plasma-fractal haze added, then rescaled to the image's maximum",
    params=(
        # Haze weight: =U(1.5, 3) spans the severities (ImageNet-C).
        Param("strength", "float", 2.5, "weight of the haze (0-1 fractal) on [0, 1] values",
              low=0.0, high=10.0, sample=(1.5, 3.0)),
        # Roughness: =U(1.4, 2) spans the severities; smaller is patchier.
        Param("decay", "float", 1.7, "fractal amplitude falls by decay^2 per octave (smaller "
              "= more fine structure)", low=1.05, high=4.0, sample=(1.4, 2.0)),
        _grain_param(),
    ),
    severity=tuple({"strength": s, "decay": d, "grain": _GRAIN} for s, d in _FOG_224),
    imagenet224=tuple({"strength": s, "decay": d, "grain": 1.0} for s, d in _FOG_224),
    cost_note="a diamond-square fractal of the next power of two above the frame (1024^2 "
              "at grain 1, 512^2 at the frame grain)",
))

# ---------------------------------------------------------------------------------------------
# frost

_FROST_224 = ((1.0, 0.4), (0.8, 0.6), (0.7, 0.7), (0.65, 0.7), (0.6, 0.75))


def frost(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    h, w = image.shape[:2]
    ice = frost_texture(rng, h, w, float(p["crystal_px"]))
    out = float(p["image_weight"]) * image.astype(np.float32) + float(p["frost_weight"]) * ice
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


register(FaultSpec(
    name="frost",
    family="weather",
    fn=frost,
    summary="frost on the lens: image_weight * image + frost_weight * a procedural ice texture",
    params=(
        # Image weight: =U(0.6, 1) spans the severities (ImageNet-C).
        Param("image_weight", "float", 0.7, "weight of the image", low=0.0, high=2.0,
              sample=(0.6, 1.0)),
        # Frost weight: =U(0.4, 0.75) spans the severities (ImageNet-C).
        Param("frost_weight", "float", 0.7, "weight of the frost texture (0-255 values)",
              low=0.0, high=2.0, sample=(0.4, 0.75)),
        Param("crystal_px", "float", _px(24.0), "typical ice needle length [px]", low=2.0,
              high=500.0, pixels=True),
    ),
    severity=tuple({"image_weight": a, "frost_weight": b, "crystal_px": _px(24.0)}
                   for a, b in _FROST_224),
    imagenet224=tuple({"image_weight": a, "frost_weight": b, "crystal_px": 24.0}
                      for a, b in _FROST_224),
    color_only=True,
    cost_note="the ice texture draws ~10 anti-aliased needles per clump in Python "
              "(~100-300 clumps per frame)",
))

# ---------------------------------------------------------------------------------------------
# snow

# ImageNet-C on 224 images: (loc, scale, zoom, threshold, blur radius r, blur sigma, mix).
_SNOW_224 = ((0.1, 0.3, 3.0, 0.5, 10, 4, 0.8), (0.2, 0.3, 2.0, 0.5, 12, 4, 0.7),
             (0.55, 0.3, 4.0, 0.9, 12, 8, 0.7), (0.55, 0.3, 4.5, 0.85, 12, 8, 0.65),
             (0.55, 0.3, 2.5, 0.85, 12, 12, 0.55))


def snow(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    h, w = image.shape[:2]
    # Flakes: N(loc, spread) on cells of flake_px, enlarged bilinearly, below threshold -> 0.
    layer = normal_field(rng, h, w, float(p["loc"]), float(p["spread"]), float(p["flake_px"]))
    layer[layer < float(p["threshold"])] = 0.0
    np.clip(layer, 0.0, 1.0, out=layer)
    angle = p["angle"]
    if angle is None:
        # Fall direction: =U(-135, -45) deg (downward, +-45 deg; ImageNet-C).
        angle = float(rng.uniform(-135.0, -45.0))
    k, anchor = streak_kernel(float(p["length"]), float(p["sigma"]), round(float(angle), 2))
    layer = cv2.filter2D(layer, -1, k, anchor=anchor, borderType=cv2.BORDER_REPLICATE)
    layer = np.rint(layer * 255.0) / 255.0  # the streaked flakes as 8-bit, as ImageNet-C
    flakes = layer + layer[::-1, ::-1]  # and the same flakes turned 180 degrees
    x = image.astype(np.float32) / 255.0
    # Whitened, low-contrast scene: blend with max(x, 1.5 gray + 0.5).
    white = np.maximum(x, (1.5 * _gray(x) + 0.5)[..., None] if x.ndim == 3 else 1.5 * x + 0.5)
    mix = float(p["whiten"])
    x = (1.0 - mix) * x + mix * white
    return _to_uint8(x + (flakes if x.ndim == 2 else flakes[..., None]))


register(FaultSpec(
    name="snow",
    family="weather",
    fn=snow,
    summary="snow: streaked flakes (thresholded noise, motion-blurred) over a whitened scene",
    params=(
        # Flake noise mean: =U(0.1, 0.55) spans the severities (ImageNet-C).
        Param("loc", "float", 0.55, "mean of the flake noise", low=-1.0, high=2.0,
              sample=(0.1, 0.55)),
        Param("spread", "float", 0.3, "std of the flake noise", low=0.0, high=2.0),
        # Flake size: =U(4.3, 9.6) px spans the severities (ImageNet-C's zoom 2-4.5 x 2.14).
        Param("flake_px", "float", _px(4.0), "size of one noise cell: the flake size [px]",
              low=0.25, high=64.0, sample=(4.3, 9.6), pixels=True),
        # Flake threshold: =U(0.5, 0.9) spans the severities; higher = fewer flakes.
        Param("threshold", "float", 0.9, "noise below this is no flake", low=0.0, high=2.0,
              sample=(0.5, 0.9)),
        Param("length", "float", _px(24.0), "streak length [px]", low=0.0, high=256.0,
              sample=(42.9, 51.4), pixels=True),
        Param("sigma", "float", _px(8.0), "Gaussian std of the streak weights [px]", low=0.1,
              high=256.0, sample=(8.6, 25.7), pixels=True),
        # Fall direction: =U(-135, -45) deg when None (drawn from rng per frame).
        Param("angle", "float", None, "streak direction [deg, counter-clockwise from +x]; "
              "None draws U(-135, -45) per frame", low=-360.0, high=360.0, nullable=True),
        # Whitening: =U(0.2, 0.45) spans the severities (ImageNet-C's 1 - 0.8..0.55).
        Param("whiten", "float", 0.3, "blend weight of the whitened scene", low=0.0, high=1.0,
              sample=(0.2, 0.45)),
    ),
    severity=tuple({"loc": a, "spread": b, "flake_px": _px(z), "threshold": t,
                    "length": _px(2 * r), "sigma": _px(s), "whiten": round(1 - m, 2)}
                   for a, b, z, t, r, s, m in _SNOW_224),
    imagenet224=tuple({"loc": a, "spread": b, "flake_px": z, "threshold": t,
                       "length": float(2 * r), "sigma": float(s), "whiten": round(1 - m, 2)}
                      for a, b, z, t, r, s, m in _SNOW_224),
    cost_note="a long oblique streak kernel over the flake layer (DFT convolution)",
))

# ---------------------------------------------------------------------------------------------
# spatter

# ImageNet-C on 224 images: (loc, scale, sigma, threshold, gain or soften, mud).
_SPATTER_224 = ((0.65, 0.3, 4.0, 0.69, 0.6, False), (0.65, 0.3, 3.0, 0.68, 0.6, False),
                (0.65, 0.3, 2.0, 0.68, 0.5, False), (0.65, 0.3, 1.0, 0.65, 1.5, True),
                (0.67, 0.4, 1.0, 0.65, 1.5, True))
_WATER_RGB = np.array([175, 238, 238], np.float32) / 255.0  # pale turquoise
_MUD_RGB = np.array([63, 42, 20], np.float32) / 255.0  # mud brown
_EMBOSS = np.array([[-2, -1, 0], [-1, 1, 1], [0, 1, 2]], np.float32)


def _water_shading(liquid: np.ndarray) -> np.ndarray:
    """Bright rims of the drops: distance to the drops' edges (Canny), truncated at 20 cells,
    smoothed, equalized and embossed, times the liquid layer; normalized to max 1."""
    edges = cv2.Canny((liquid * 255).astype(np.uint8), 50, 150)
    dist = cv2.distanceTransform(255 - edges, cv2.DIST_L2, 5)
    dist = np.minimum(dist, 20.0)
    dist = cv2.blur(dist, (3, 3)).astype(np.uint8)
    dist = cv2.equalizeHist(dist)
    dist = cv2.filter2D(dist, cv2.CV_8U, _EMBOSS)
    shade = liquid * cv2.blur(dist, (3, 3)).astype(np.float32)
    top = float(shade.max())
    return shade / top if top > 0 else shade


def spatter(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    h, w = image.shape[:2]
    grain = float(p["grain"])
    gh, gw = _cells(h, w, grain)
    # The liquid: N(loc, spread) per cell, smoothed (sigma cells), below threshold -> dry.
    liquid = (float(p["loc"]) + float(p["spread"]) * rng.standard_normal((gh, gw))
              ).astype(np.float32)
    liquid = _blur(liquid, float(p["sigma"]) / grain)
    thr = float(p["threshold"])
    liquid[liquid < thr] = 0.0
    x = image.astype(np.float32) / 255.0
    if p["mode"] == "water":
        m = _water_shading(liquid) * float(p["gain"])
        m = enlarge(m, h, w, grain) if (gh, gw) != (h, w) else m
        out = x + m[..., None] * _WATER_RGB if x.ndim == 3 else x + m * float(
            _WATER_RGB @ np.array([0.299, 0.587, 0.114], np.float32))
        return _to_uint8(out)
    mud = _blur((liquid > thr).astype(np.float32), float(p["soften"]) / grain)
    mud[mud < 0.8] = 0.0  # opaque mud, soft-edged only inside
    mud = enlarge(mud, h, w, grain) if (gh, gw) != (h, w) else mud
    if x.ndim == 2:
        return _to_uint8(x * (1 - mud) + mud * float(_MUD_RGB @ np.array([0.299, 0.587, 0.114],
                                                                           np.float32)))
    return _to_uint8(x * (1 - mud[..., None]) + mud[..., None] * _MUD_RGB)


register(FaultSpec(
    name="spatter",
    family="weather",
    fn=spatter,
    summary="spatter on the lens: water drops (bright turquoise rims) or opaque mud blobs",
    params=(
        # Kind: water or mud, =1/2 each (ImageNet-C: water at severities 1-3, mud at 4-5).
        Param("mode", "str", "water", "'water': translucent drops; 'mud': opaque brown blobs",
              choices=("water", "mud"), sample=("water", "mud")),
        Param("loc", "float", 0.65, "mean of the liquid noise", low=0.0, high=2.0),
        Param("spread", "float", 0.3, "std of the liquid noise", low=0.0, high=2.0),
        # Smoothing: =U(2.1, 8.6) px spans the severities (ImageNet-C's 1-4 cells x 2.14).
        Param("sigma", "float", _px(2.0), "Gaussian std of the liquid's smoothing [px]: "
              "larger = bigger, rarer drops", low=0.1, high=100.0, sample=(2.1, 8.6), pixels=True),
        Param("threshold", "float", 0.68, "liquid below this is dry", low=0.0, high=2.0,
              sample=(0.65, 0.69)),
        Param("gain", "float", 0.5, "water: brightness of the drop rims", low=0.0, high=4.0),
        Param("soften", "float", _px(1.5), "mud: Gaussian std of the blob edges [px]",
              low=0.0, high=100.0, pixels=True),
        _grain_param(),
    ),
    severity=tuple({"mode": "mud" if mud else "water", "loc": a, "spread": b, "sigma": _px(s),
                    "threshold": t, **({"soften": _px(g)} if mud else {"gain": g}),
                    "grain": _GRAIN} for a, b, s, t, g, mud in _SPATTER_224),
    imagenet224=tuple({"mode": "mud" if mud else "water", "loc": a, "spread": b, "sigma": s,
                       "threshold": t, **({"soften": g} if mud else {"gain": g}),
                       "grain": 1.0} for a, b, s, t, g, mud in _SPATTER_224),
    cost_note="a Canny, a distance transform and three blurs on the texture grid, then an "
              "enlargement to the frame",
))
