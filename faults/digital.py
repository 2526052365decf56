"""Digital faults: JPEG compression, pixelation and elastic warping (ImageNet-C's digital family).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import cv2
import numpy as np

from faults.base import FaultSpec, Param, register
from faults.errors import CodecError

# ---------------------------------------------------------------------------------------------


def jpeg_compression(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                     ) -> np.ndarray:
    q = [cv2.IMWRITE_JPEG_QUALITY, int(p["quality"])]
    gray = image.ndim == 2
    # OpenCV's codec expects BGR: convert so luma/chroma are computed from the right channels.
    ok, buf = cv2.imencode(".jpg", image if gray else cv2.cvtColor(image, cv2.COLOR_RGB2BGR), q)
    dec = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE if gray else cv2.IMREAD_COLOR) if ok else None
    if dec is None:
        raise CodecError("OpenCV failed to JPEG-encode/decode the frame (opencv build lacks JPEG?)")
    return np.asarray(dec if gray else cv2.cvtColor(dec, cv2.COLOR_BGR2RGB))


register(FaultSpec(
    name="jpeg_compression",
    family="digital",
    fn=jpeg_compression,
    summary="JPEG encode/decode at the given quality (8x8 block and chroma artifacts)",
    params=(
        # Quality: =U{7..25} spans the severities (ImageNet-C); lower is worse.
        Param("quality", "int", 15, "JPEG quality (100 best, 1 worst)", low=1, high=100,
              sample=(7, 25)),
    ),
    severity=tuple({"quality": q} for q in (25, 18, 15, 10, 7)),
    imagenet224=tuple({"quality": q} for q in (25, 18, 15, 10, 7)),  # scale-free
    random=False,
))

# ---------------------------------------------------------------------------------------------


_PIXELATE_224 = (0.6, 0.5, 0.4, 0.3, 0.25)


@lru_cache(maxsize=16)
def _box_bins(n_in: int, n_out: int) -> tuple[np.ndarray, np.ndarray]:
    """Start index and size of each low-res pixel's source run: pixel i averages the source
    pixels whose centers fall in its footprint ``[i, i + 1) * n_in / n_out`` (a box filter
    sampled at pixel centers; INTER_AREA for integer ratios, PIL's BOX for any ratio)."""
    centers = np.arange(n_in) + 0.5
    owner = np.minimum(np.floor(centers * n_out / n_in).astype(np.int64), n_out - 1)
    counts = np.bincount(owner, minlength=n_out)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return starts, counts


def _box_means(image: np.ndarray, sh: int, sw: int) -> np.ndarray:
    """(sh, sw[, 3]) uint8 box means of ``image`` (sums from its integral image)."""
    h, w = image.shape[:2]
    s0, c0 = _box_bins(h, sh)
    s1, c1 = _box_bins(w, sw)
    e0, e1 = s0 + c0, s1 + c1
    ii = cv2.integral(image)  # (h + 1, w + 1[, 3]) int32 sums
    sums = ii[e0][:, e1] - ii[s0][:, e1] - ii[e0][:, s1] + ii[s0][:, s1]
    area = (c0[:, None] * c1[None, :]).astype(np.float64)
    mean = sums / (area[..., None] if sums.ndim == 3 else area)
    return np.clip(np.rint(mean), 0, 255).astype(np.uint8)


def pixelate(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    h, w = image.shape[:2]
    f = float(p["factor"])
    sw, sh = max(1, int(w * f + 1e-9)), max(1, int(h * f + 1e-9))
    if (sw, sh) == (w, h):
        return image.copy()
    if h % sh == 0 and w % sw == 0:  # whole blocks: the same means, OpenCV's fast path
        low = cv2.resize(image, (sw, sh), interpolation=cv2.INTER_AREA)
    else:
        low = _box_means(image, sh, sw)
    # INTER_NEAREST_EXACT samples the nearest source pixel center (as PIL's NEAREST does);
    # plain INTER_NEAREST shifts the blocks by up to one source pixel.
    return cv2.resize(low, (w, h), interpolation=cv2.INTER_NEAREST_EXACT)


register(FaultSpec(
    name="pixelate",
    family="digital",
    fn=pixelate,
    summary="pixelation: box-downsample by factor, then nearest-neighbour upsample",
    params=(
        # Resolution factor: =U(0.117, 0.28) spans the severities; 1 = unchanged.
        Param("factor", "float", 0.187, "resolution factor of the low-resolution image",
              low=0.01, high=1.0, sample=(0.117, 0.28)),
    ),
    # ImageNet-C's factors 0.6-0.25 are relative to a 224-pixel image: on a 480-pixel frame
    # the same low-resolution image (134-56 px tall) is a factor 224/480 smaller, i.e. blocks
    # of 3.6-8.6 px.
    severity=tuple({"factor": round(c * 224.0 / 480.0, 4)} for c in _PIXELATE_224),
    imagenet224=tuple({"factor": c} for c in _PIXELATE_224),
    random=False,
))

# ---------------------------------------------------------------------------------------------

_SCALE_224 = 480.0 / 224.0


@lru_cache(maxsize=32)
def _smoothing_kernel(sigma: float) -> tuple[np.ndarray, float]:
    """A Gaussian of std ``sigma`` truncated at 3 sigma, and the RMS it leaves of unit white
    noise in 2-D (``sum(k^2)``, the 1-D sum squared then square-rooted)."""
    r = max(1, int(math.ceil(3.0 * sigma)))
    x = np.arange(-r, r + 1, dtype=np.float64)
    k = np.exp(-(x * x) / (2.0 * sigma * sigma))
    k /= k.sum()
    rms = float((k * k).sum())
    out = k.astype(np.float32)[:, None]
    out.setflags(write=False)
    return out, rms


def elastic_transform(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator
                      ) -> np.ndarray:
    amplitude, sigma = float(p["amplitude"]), float(p["sigma"])
    h, w = image.shape[:2]
    if amplitude == 0.0:
        return image.copy()
    k, rms = _smoothing_kernel(sigma)
    # Displacement field: white N(0, 1) per pixel and axis, Gaussian-smoothed (std sigma),
    # scaled to an RMS of `amplitude` px per axis.
    noise = rng.standard_normal((2, h, w), dtype=np.float32)
    gain = amplitude / rms
    dx = cv2.sepFilter2D(noise[0], -1, k, k, borderType=cv2.BORDER_REFLECT) * gain
    dy = cv2.sepFilter2D(noise[1], -1, k, k, borderType=cv2.BORDER_REFLECT) * gain
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    return cv2.remap(image, xx + dx, yy + dy, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REFLECT_101)


# ImageNet-C's elastic transform on 224 images: a field U(-1.12, 1.12) px per pixel (0.005 of
# the height), Gaussian-smoothed with sigma 2.24 px (0.01 of the height, truncated at 3
# sigma), times alpha = 250 x (0.05, 0.065, 0.085, 0.1, 0.12): RMS displacements per axis of
# 1.02-2.45 px (computed from those constants: _imagenet_elastic_rms).
_ELASTIC_ALPHA = tuple(250.0 * a for a in (0.05, 0.065, 0.085, 0.1, 0.12))


def _imagenet_elastic_rms(alpha: float, size: int = 224) -> float:
    _, rms = _smoothing_kernel(0.01 * size)
    return alpha * (0.005 * size) / math.sqrt(3.0) * rms


register(FaultSpec(
    name="elastic_transform",
    family="digital",
    fn=elastic_transform,
    summary="elastic warp: every pixel displaced by a smooth random field (bilinear resampling)",
    params=(
        # RMS displacement: =U(2.2, 5.2) px spans the severities (ImageNet-C's x 2.14).
        Param("amplitude", "float", 3.7, "RMS displacement per axis [px]", low=0.0, high=100.0,
              sample=(2.2, 5.2), pixels=True),
        # Smoothness: 4.8 px on frames (ImageNet-C's 0.01 of the image height).
        Param("sigma", "float", 4.8, "Gaussian std of the field's smoothing [px]: its "
              "correlation length", low=0.5, high=100.0, pixels=True),
    ),
    severity=tuple({"amplitude": round(_imagenet_elastic_rms(a) * _SCALE_224, 2),
                    "sigma": round(2.24 * _SCALE_224, 2)} for a in _ELASTIC_ALPHA),
    imagenet224=tuple({"amplitude": round(_imagenet_elastic_rms(a), 3), "sigma": 2.24}
                      for a in _ELASTIC_ALPHA),
    cost_note="two float blurs of a 480x640 noise field (29 taps) and a bilinear remap",
))
