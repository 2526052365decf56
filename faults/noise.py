"""Noise faults: the paper's Gaussian noise (two modes) and ImageNet-C's shot, impulse, speckle.

Every noise value is drawn independently per channel value (per element of the array), as in
the paper's code and ImageNet-C. All four are sampled exactly (to float64 precision) through
:mod:`faults._sampling`: the output given the clean integer value is a discrete distribution,
so a 16-bit uniform draw plus a lookup table replaces a float normal/Poisson draw per value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import cv2
import numpy as np

from faults._sampling import BITS_1D, Discrete1D, PerValue, uniform_bits
from faults.base import FaultSpec, Param, register

# ---------------------------------------------------------------------------------------------
# gaussian_noise


@lru_cache(maxsize=64)
def _gaussian_int_noise(sigma: float, mode: str) -> Discrete1D:
    """The integer noise K added to each channel value.

    ``clip``: the output is ``clip(round(v + sigma*z))`` and, v being an integer,
    ``round(v + sigma*z) = v + round(sigma*z)``: K = round(sigma*z), P(K <= j) = Phi((j+.5)/s).
    ``uint8_wrap``: the released code casts ``sigma*z`` to uint8, which on x86 truncates toward
    zero then wraps modulo 256: K = trunc(sigma*z), P(K <= j) = Phi((j+1)/s) for j >= 0 and
    Phi(j/s) for j < 0. Mass beyond 9 sigma (< 1e-18) is lumped into the extreme values.
    """
    from scipy.special import ndtr  # lazy: scipy.special costs ~0.2 s to import

    j_max = int(math.ceil(9.0 * sigma)) + 2
    j = np.arange(-j_max, j_max + 1, dtype=np.int64)
    if mode == "clip":
        cdf = ndtr((j + 0.5) / sigma)
    else:
        cdf = np.where(j >= 0, ndtr((j + 1.0) / sigma), ndtr(j / sigma))
    return Discrete1D.build(j, cdf)


def gaussian_noise(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                   ) -> np.ndarray:
    sigma = float(p["sigma"])
    if sigma == 0.0:
        return image.copy()
    k = _gaussian_int_noise(sigma, p["mode"]).sample(rng, image.shape)  # int16 noise
    if p["mode"] == "clip":
        return cv2.add(image, k, dtype=cv2.CV_8U)  # saturate(v + K): the clip to [0, 255]
    # uint8_wrap: noise.astype(uint8) == K mod 256 (two's complement), then cv2.add saturates:
    # a negative K = -n becomes 256 - n and v + 256 - n >= 255 whenever v >= n - 1.
    return cv2.add(image, k.astype(np.uint8))


def wrap_saturated_fraction(sigma: float) -> float:
    """P(K <= -1) = Phi(-1/sigma): the fraction of values driven to 255 by ``uint8_wrap``.

    Exact for pixels with ``v >= 9*sigma`` and ``v + 9*sigma < 255`` (almost every pixel of a
    rendered scene): every negative sample saturates, no positive one does.
    """
    from scipy.special import ndtr

    return float(ndtr(-1.0 / sigma))


register(FaultSpec(
    name="gaussian_noise",
    family="paper",
    fn=gaussian_noise,
    summary="zero-mean Gaussian noise per channel value; 'clip' is correct noise, "
            "'uint8_wrap' is the released code (negative samples wrap to ~255: salt)",
    params=(
        # Noise std: =U(20, 97) for clip (ImageNet-C), =U(1.5, 3.0) for uint8_wrap (the paper).
        Param("sigma", "float", 20.0, "noise std [intensity units 0-255]; paper U(1.5, 3.0)",
              low=0.0, high=128.0, sample={"clip": (20.0, 97.0), "uint8_wrap": (1.5, 3.0)}),
        Param("mode", "str", "clip", "'clip': add in float, clip to [0,255]; 'uint8_wrap': the "
              "released code's astype(uint8) then cv2.add", choices=("clip", "uint8_wrap")),
    ),
    # ImageNet-C's [.08, .12, .18, .26, .38] x 255.
    severity=tuple({"sigma": s, "mode": "clip"} for s in (20.0, 31.0, 46.0, 66.0, 97.0)),
    imagenet224=tuple({"sigma": round(c * 255.0, 2), "mode": "clip"}
                      for c in (0.08, 0.12, 0.18, 0.26, 0.38)),
    severity_by=("mode", {
        "clip": tuple({"sigma": s, "mode": "clip"} for s in (20.0, 31.0, 46.0, 66.0, 97.0)),
        # The paper's range 1.5-3.0 in five equal steps.
        "uint8_wrap": tuple({"sigma": s, "mode": "uint8_wrap"}
                            for s in (1.5, 1.875, 2.25, 2.625, 3.0)),
    }),
))

# ---------------------------------------------------------------------------------------------
# shot_noise (Poisson)


@lru_cache(maxsize=8)  # 2 MiB table + 1 MiB CDFs each
def _shot_table(photons: float) -> PerValue:
    """out = min(255, floor(k*255/photons + .5)), k ~ Poisson(photons * v / 255)."""
    from scipy.special import pdtr

    v = np.arange(256, dtype=np.float64)[:, None]
    j = np.arange(256, dtype=np.float64)[None, :]
    k_max = np.ceil((j + 0.5) * photons / 255.0) - 1.0  # largest k with out(k) <= j
    cdf = np.where(k_max >= 0, pdtr(np.maximum(k_max, 0), photons * v / 255.0), 0.0)
    return PerValue.build(cdf)


def shot_noise(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    return _shot_table(float(p["photons"])).sample(rng, image)


register(FaultSpec(
    name="shot_noise",
    family="noise",
    fn=shot_noise,
    summary="photon (Poisson) noise: each value v becomes Poisson(photons*v/255)*255/photons",
    params=(
        # Photons at full scale: =LogU(3, 60) spans ImageNet-C's severities; fewer = noisier.
        Param("photons", "float", 12.0, "expected photon count of a 255 value; fewer is noisier",
              low=0.5, high=10000.0, sample=(3.0, 60.0), log=True),
    ),
    severity=tuple({"photons": s} for s in (60.0, 25.0, 12.0, 5.0, 3.0)),  # ImageNet-C
    imagenet224=tuple({"photons": s} for s in (60.0, 25.0, 12.0, 5.0, 3.0)),  # scale-free
    cost_note="one random gather per channel value from a 2 MiB per-value table, plus exact "
              "resolution of straddling bins: ~3-5 ms alone, up to 2x when the cache is shared",
))

# ---------------------------------------------------------------------------------------------
# speckle_noise (multiplicative Gaussian)


@lru_cache(maxsize=8)  # 2 MiB table + 1 MiB CDFs each
def _speckle_table(sigma: float) -> PerValue:
    """out = clip(floor(v + v*sigma*z + .5)): P(out <= j | v) = Phi((j + .5 - v) / (v*sigma))."""
    from scipy.special import ndtr

    v = np.arange(256, dtype=np.float64)[:, None]
    j = np.arange(256, dtype=np.float64)[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        cdf = ndtr((j + 0.5 - v) / (v * sigma))
    cdf[0, :] = 1.0  # v = 0 stays 0
    return PerValue.build(cdf)


def speckle_noise(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                  ) -> np.ndarray:
    sigma = float(p["sigma"])
    if sigma == 0.0:
        return image.copy()
    return _speckle_table(sigma).sample(rng, image)


register(FaultSpec(
    name="speckle_noise",
    family="noise",
    fn=speckle_noise,
    summary="multiplicative Gaussian noise: v + v*sigma*z, clipped",
    params=(
        # Relative std: =U(0.15, 0.6) spans ImageNet-C's severities.
        Param("sigma", "float", 0.35, "relative std (fraction of the value)", low=0.0, high=5.0,
              sample=(0.15, 0.6)),
    ),
    severity=tuple({"sigma": s} for s in (0.15, 0.2, 0.35, 0.45, 0.6)),  # ImageNet-C
    imagenet224=tuple({"sigma": s} for s in (0.15, 0.2, 0.35, 0.45, 0.6)),  # scale-free
    cost_note="one random gather per channel value from a 2 MiB per-value table, plus exact "
              "resolution of straddling bins: ~3-5 ms alone, up to 2x when the cache is shared",
))

# ---------------------------------------------------------------------------------------------
# impulse_noise (salt and pepper)


def _category_mask(u: np.ndarray, rng: np.random.Generator, threshold: float, below: bool
                   ) -> np.ndarray:
    """uint8 mask (255/0) of ``U < threshold`` (``below``) or ``U >= threshold``, exactly.

    ``U = (u + r) / 2^16`` with ``u`` the 16-bit draw; only values with ``u`` equal to
    ``floor(threshold * 2^16)`` are undecided by ``u`` and draw ``r ~ U(0, 1)``.
    """
    t = threshold * (1 << BITS_1D)
    edge = math.floor(t)
    # 0/1 as uint8, negated to 0/255 (uint8 wraps); per element, not cv2's per-channel Scalar.
    mask = np.negative(((u < edge) if below else (u > edge)).view(np.uint8))
    frac = t - edge
    if frac > 0 and edge < (1 << BITS_1D):
        idx = np.flatnonzero(u.reshape(-1) == edge)
        if idx.size:
            r = rng.random(idx.size)
            hit = (r < frac) if below else (r >= frac)
            mask.reshape(-1)[idx] = np.where(hit, 255, 0).astype(np.uint8)
    elif not below and edge < (1 << BITS_1D):
        mask[u == edge] = 255  # threshold on a bin edge: that bin is entirely above
    return mask


def impulse_noise(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                  ) -> np.ndarray:
    amount, salt = float(p["amount"]), float(p["salt_ratio"])
    if amount == 0.0:
        return image.copy()
    # One uniform U per value: U < amount*(1-salt) -> 0 (pepper); U >= 1 - amount*salt -> 255.
    u = uniform_bits(rng, image.shape, BITS_1D)
    pepper = _category_mask(u, rng, amount * (1.0 - salt), below=True)
    salted = _category_mask(u, rng, 1.0 - amount * salt, below=False)
    out = cv2.subtract(image, pepper)  # saturating: 0 where pepper
    return np.asarray(cv2.add(out, salted))  # saturating: 255 where salt


register(FaultSpec(
    name="impulse_noise",
    family="noise",
    fn=impulse_noise,
    summary="salt-and-pepper: each channel value independently set to 0 or 255",
    params=(
        # Fraction of channel values hit: =U(0.03, 0.27) spans ImageNet-C's severities.
        Param("amount", "float", 0.09, "fraction of channel values replaced", low=0.0, high=1.0,
              sample=(0.03, 0.27)),
        Param("salt_ratio", "float", 0.5, "fraction of the replaced values set to 255 (salt)",
              low=0.0, high=1.0),
    ),
    severity=tuple({"amount": s} for s in (0.03, 0.06, 0.09, 0.17, 0.27)),  # ImageNet-C
    imagenet224=tuple({"amount": s} for s in (0.03, 0.06, 0.09, 0.17, 0.27)),  # scale-free
))
