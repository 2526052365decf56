"""A torchvision-v2-style transform: one fault at one severity, reproducible per image.

::

    from faults import FaultTransform
    t = FaultTransform("fog", severity=3, seed=0)
    out = t(img)                     # numpy (H, W, 3) uint8, a torch tensor or a PIL image
    out = t(img, key=17)             # the draw of item 17: the same bytes in any process
    torchvision.transforms.v2.Compose([FaultTransform("snow", 2), v2.ToDtype(...)])
    F2FDataset("blur.h5", transform=FaultTransform("motion_blur", 4, seed=1))

Types in, types out, as torchvision's v2 transforms: a numpy array stays an (H, W[, 3])
uint8 array; a torch tensor is (..., C, H, W) with C = 1 or 3, uint8, or float in [0, 1]
(quantized to 8 bits for the fault and returned as float; leading dimensions are a batch);
a PIL image stays a PIL image of the same mode (L or RGB).

Seeding: the fault's generator is ``np.random.default_rng([seed, key])``. ``key`` is the item's
index where the caller knows it (``F2FDataset`` passes it), otherwise a 64-bit digest of the
image bytes: the same image always gets the same corruption, in any ``DataLoader`` worker
and in any order, and a fixed corrupted test set needs no stored copy. For a fresh draw per
epoch, change ``seed`` (e.g. ``t.seed = epoch``).

torch and PIL are imported only when such an input arrives: ``faults`` needs neither.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

from faults.base import Scale, apply, params_for, spec
from faults.errors import InvalidParameterError


def image_key(image: np.ndarray) -> int:
    """A 63-bit digest of an image's shape and bytes (the default per-image seed key)."""
    h = hashlib.blake2b(digest_size=8)
    h.update(str(image.shape).encode())
    h.update(np.ascontiguousarray(image).tobytes())
    return int.from_bytes(h.digest(), "little") >> 1


class FaultTransform:
    """Apply fault ``name`` at ``severity`` (1-5) to an image; see the module docstring.

    Args:
        name: a fault of ``faults.names()`` (ImageNet-C's corruptions included).
        severity: 1-5, mapped to parameters by :func:`faults.params_for` at ``scale``.
        seed: base seed of the per-image generators.
        scale: ``"frame"`` (480x640 tables) or ``"imagenet224"`` (ImageNet-C's constants).
        **fixed: parameters overriding the severity table (e.g. ``angle=0.0``).
    """

    accepts_key = True  # F2FDataset passes key=index

    def __init__(self, name: str, severity: int = 3, seed: int = 0, *,
                 scale: Scale = "frame", **fixed: Any) -> None:
        self.name = name
        self.severity = severity
        self.params = params_for(name, severity, scale=scale, **fixed)
        self.scale = scale
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InvalidParameterError(f"seed={seed!r} is not valid; valid: an integer >= 0")
        self.seed = int(seed)
        self._color_only = spec(name).color_only

    def __repr__(self) -> str:
        return (f"FaultTransform({self.name!r}, severity={self.severity}, seed={self.seed}, "
                f"scale={self.scale!r})")

    def rng(self, image: np.ndarray, key: int | None = None, item: int | None = None
            ) -> np.random.Generator:
        """The generator for ``image``: ``default_rng([seed, key])`` (``key`` defaults to
        :func:`image_key`); image ``item`` of a keyed batch gets ``[seed, key, item]``."""
        k = image_key(image) if key is None else int(key)
        return np.random.default_rng([self.seed, k] + ([] if item is None else [int(item)]))

    def apply_array(self, image: np.ndarray, key: int | None = None, item: int | None = None
                    ) -> np.ndarray:
        """The fault on one uint8 (H, W) or (H, W, 3) array."""
        rng = self.rng(image, key, item)
        if self._color_only and image.ndim == 2:
            rgb = np.ascontiguousarray(np.repeat(image[..., None], 3, axis=2))
            out = apply(rgb, self.name, rng=rng, **self.params)
            return np.ascontiguousarray(out[..., 0]) if _is_gray_out(out) else _luma(out)
        return apply(image, self.name, rng=rng, **self.params)

    def __call__(self, image: Any, key: int | None = None) -> Any:
        if isinstance(image, np.ndarray):
            if image.ndim == 3 and image.shape[2] == 1:
                return self.apply_array(image[..., 0], key)[..., None]
            return self.apply_array(image, key)
        module = type(image).__module__
        if module.startswith("torch"):
            return self._tensor(image, key)
        if module.startswith("PIL"):
            return self._pil(image, key)
        raise InvalidParameterError(
            f"FaultTransform takes a numpy uint8 array, a torch tensor (..., C, H, W) or a PIL "
            f"image, got {type(image).__name__}"
        )

    def _tensor(self, x: Any, key: int | None) -> Any:
        import torch

        if x.ndim < 3 or x.shape[-3] not in (1, 3):
            raise InvalidParameterError(
                f"a tensor image must be (..., C, H, W) with C = 1 or 3, got {tuple(x.shape)}"
            )
        is_float = x.dtype.is_floating_point
        if not is_float and x.dtype != torch.uint8:
            raise InvalidParameterError(f"tensor dtype {x.dtype} is not valid; valid: uint8 or "
                                        "float in [0, 1]")
        lead = tuple(x.shape[:-3])
        flat = x.reshape((-1,) + tuple(x.shape[-3:]))
        outs = []
        for i, img in enumerate(flat):
            a = img.detach().cpu()
            a = (a.clamp(0, 1).mul(255).round().to(torch.uint8) if is_float else a)
            hwc = a.permute(1, 2, 0).numpy()
            hwc = hwc[..., 0] if hwc.shape[2] == 1 else hwc
            item = None if key is None or len(flat) == 1 else i
            out = self.apply_array(np.ascontiguousarray(hwc), key, item)
            out = out[..., None] if out.ndim == 2 else out
            outs.append(torch.from_numpy(np.ascontiguousarray(out)).permute(2, 0, 1))
        y = torch.stack(outs).reshape(lead + tuple(outs[0].shape)).to(x.device)
        return y.to(x.dtype).div(255.0) if is_float else y

    def _pil(self, img: Any, key: int | None) -> Any:
        from PIL import Image

        if img.mode not in ("L", "RGB"):
            img = img.convert("RGB")
        return Image.fromarray(self.apply_array(np.asarray(img), key))


def _is_gray_out(rgb: np.ndarray) -> bool:
    return bool(np.array_equal(rgb[..., 0], rgb[..., 1]) and
                np.array_equal(rgb[..., 1], rgb[..., 2]))


def _luma(rgb: np.ndarray) -> np.ndarray:
    import cv2

    return np.asarray(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
