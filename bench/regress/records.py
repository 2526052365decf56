"""Content hashes and thumbnails of what a case produced.

Hashes cover exact bytes (dtype, shape and data), so any change in a pixel, a depth value,
a planned waypoint or a label shows. Thumbnails (32x24 RGB, area-averaged) let two runs on
different renderers be compared within a tolerance instead.
"""

from __future__ import annotations

import base64
import hashlib
from typing import Any

import cv2
import numpy as np

THUMB_WH = (32, 24)  # (width, height) of a stored thumbnail [px]
SHORT = 16  # hex digits kept of a per-seed hash


class Hasher:
    """SHA-256 over a sequence of arrays and scalars, each prefixed by its dtype and shape."""

    def __init__(self) -> None:
        self.h = hashlib.sha256()

    def add(self, value: Any) -> Hasher:
        if isinstance(value, str):
            self.h.update(b"s" + value.encode() + b"\0")
            return self
        a = np.ascontiguousarray(np.asarray(value))
        self.h.update(f"{a.dtype.str}{a.shape}".encode())
        self.h.update(a.tobytes())
        return self

    def hexdigest(self, n: int = SHORT) -> str:
        return self.h.hexdigest()[:n]


def combine(hashes: list[str]) -> str:
    """One hash of a case from its per-seed hashes (order matters)."""
    return hashlib.sha256("".join(hashes).encode()).hexdigest()[:SHORT]


def thumbnail(image: np.ndarray) -> str:
    """A 32x24 area-averaged RGB thumbnail of a uint8 image, base64 encoded."""
    t = cv2.resize(np.ascontiguousarray(image), THUMB_WH, interpolation=cv2.INTER_AREA)
    return base64.b64encode(np.ascontiguousarray(t, dtype=np.uint8).tobytes()).decode()


def thumbnail_diff(a: str, b: str) -> float:
    """Mean absolute difference of two thumbnails in 8-bit levels."""
    x = np.frombuffer(base64.b64decode(a), np.uint8).astype(np.int16)
    y = np.frombuffer(base64.b64decode(b), np.uint8).astype(np.int16)
    if x.shape != y.shape:
        return float("inf")
    return float(np.abs(x - y).mean())
