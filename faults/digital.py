"""Digital faults: JPEG compression and pixelation (ImageNet-C's digital family)."""

from __future__ import annotations

from collections.abc import Mapping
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
    random=False,
))

# ---------------------------------------------------------------------------------------------


def pixelate(image: np.ndarray, p: Mapping[str, Any], rng: np.random.Generator) -> np.ndarray:
    h, w = image.shape[:2]
    f = float(p["factor"])
    small = (max(1, round(w * f)), max(1, round(h * f)))
    if small == (w, h):
        return image.copy()
    low = cv2.resize(image, small, interpolation=cv2.INTER_AREA)  # box average
    return cv2.resize(low, (w, h), interpolation=cv2.INTER_NEAREST)


register(FaultSpec(
    name="pixelate",
    family="digital",
    fn=pixelate,
    summary="pixelation: box-downsample by factor, then nearest-neighbour upsample",
    params=(
        # Resolution factor: =U(0.1, 0.5) spans the severities; 1 = unchanged.
        Param("factor", "float", 0.4, "resolution factor of the low-resolution image",
              low=0.01, high=1.0, sample=(0.1, 0.5)),
    ),
    # Blocks of 2, 4, 5, 8 and 10 px, which divide 480 and 640 (ImageNet-C's 0.6-0.25 give
    # blocks that do not align with the grid, and 0.6 then damages less than 0.5).
    severity=tuple({"factor": 1.0 / b} for b in (2, 4, 5, 8, 10)),
    random=False,
))
