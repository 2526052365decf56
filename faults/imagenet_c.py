"""ImageNet-C's call: ``corrupt(image, severity, corruption_name)`` and ``get_corruption_names``.

The signature of the reference ``imagecorruptions`` package, on f2f's own implementations,
seeded per call::

    import numpy as np, faults
    rng = np.random.default_rng(seed)
    faults.get_corruption_names()                  # ImageNet-C's 15 common corruptions
    out = faults.corrupt(img, severity=3, corruption_name="fog", rng=rng)
    out = faults.corrupt(img224, 3, "motion_blur", rng=rng, scale="imagenet224")
    for i in range(19):                            # the reference's numbering
        out = faults.corrupt(img, 1, corruption_number=i, rng=rng)

``scale="frame"`` (default) uses f2f's severity tables for 480x640 frames (ImageNet-C's pixel
sizes x 480/224) and accepts every f2f fault; ``scale="imagenet224"`` uses ImageNet-C's own
constants, for 224x224 images, and accepts ImageNet-C's 19 names. Differences from the
reference (docs/faults.md, "ImageNet-C"): random corruptions need ``rng`` (the reference draws
from the global ``np.random``); the result keeps the input's shape (the reference returns 3
channels for a gray image); values are rounded, not truncated, to uint8.
"""

from __future__ import annotations

import numpy as np

from faults.base import SCALES, Scale, apply, names, params_for, spec
from faults.errors import InvalidNameError, InvalidParameterError

# ImageNet-C's corruptions in the reference's order (corruption_number indexes this tuple):
# 15 common (noise, blur, weather, digital), then 4 validation corruptions.
CORRUPTIONS: tuple[str, ...] = (
    "gaussian_noise", "shot_noise", "impulse_noise",
    "defocus_blur", "glass_blur", "motion_blur", "zoom_blur",
    "snow", "frost", "fog", "brightness",
    "contrast", "elastic_transform", "pixelate", "jpeg_compression",
    "speckle_noise", "gaussian_blur", "spatter", "saturate",
)
SUBSETS: dict[str, tuple[int, int]] = {
    "common": (0, 15), "validation": (15, 19), "all": (0, 19), "noise": (0, 3),
    "blur": (3, 7), "weather": (7, 11), "digital": (11, 15),
}


def get_corruption_names(subset: str = "common") -> list[str]:
    """ImageNet-C's corruption names of ``subset``, in the reference's order.

    Subsets: ``common`` (15), ``validation`` (4), ``all`` (19), ``noise``, ``blur``,
    ``weather``, ``digital``, and ``f2f``: every fault f2f has (ImageNet-C's and its own).
    """
    if subset == "f2f":
        return names()
    if subset not in SUBSETS:
        raise InvalidParameterError(
            f"subset={subset!r} is not valid; valid: {[*SUBSETS, 'f2f']}"
        )
    a, b = SUBSETS[subset]
    return list(CORRUPTIONS[a:b])


def corrupt(
    image: np.ndarray,
    severity: int = 1,
    corruption_name: str | None = None,
    corruption_number: int = -1,
    *,
    rng: np.random.Generator | None = None,
    scale: Scale = "frame",
) -> np.ndarray:
    """``image`` (uint8, (H, W), (H, W, 1) or (H, W, 3)) corrupted at ``severity`` 1-5.

    Name the corruption by ``corruption_name`` or by ``corruption_number`` (0-18, the index
    in :data:`CORRUPTIONS`). Random corruptions draw only from ``rng``: the same generator
    state gives the same bytes. Returns a new uint8 array of the input's shape; a gray image
    given to an RGB-only corruption (frost, spatter, saturate) is corrupted as gray RGB and
    returned as its luma.

    Raises:
        InvalidNameError: unknown name (the message lists the valid ones).
        InvalidParameterError: bad severity, number, scale, image, or a missing ``rng``.
    """
    if scale not in SCALES:
        raise InvalidParameterError(f"scale={scale!r} is not valid; valid: {list(SCALES)}")
    name = _resolve(corruption_name, corruption_number, scale)
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        raise InvalidParameterError(
            f"image must be a uint8 numpy array (H, W) or (H, W, 3), got "
            f"{image.dtype if isinstance(image, np.ndarray) else type(image).__name__}"
        )
    if image.ndim == 3 and image.shape[2] == 1:
        return corrupt(image[..., 0], severity, name, rng=rng, scale=scale)[..., None]
    s = spec(name)
    if s.random and rng is None:
        raise InvalidParameterError(
            f"{name} is random: pass rng=np.random.default_rng(seed) (f2f never draws from "
            "the global np.random, so a corrupted image can be regenerated from its seed)"
        )
    params = params_for(name, severity, scale=scale)
    if s.color_only and image.ndim == 2:
        import cv2

        rgb = np.ascontiguousarray(np.repeat(image[..., None], 3, axis=2))
        return np.asarray(cv2.cvtColor(apply(rgb, name, rng=rng, **params), cv2.COLOR_RGB2GRAY))
    return apply(image, name, rng=rng, **params)


def _resolve(corruption_name: str | None, corruption_number: int, scale: Scale) -> str:
    valid = list(CORRUPTIONS) if scale == "imagenet224" else names()
    if corruption_name is not None:
        if corruption_name not in valid:
            where = ("ImageNet-C's corruptions" if scale == "imagenet224"
                     else "f2f's faults (ImageNet-C's and its own)")
            raise InvalidNameError(
                f"unknown corruption {corruption_name!r} at scale={scale!r}; valid: "
                f"{valid} ({where})"
            )
        return corruption_name
    if isinstance(corruption_number, bool) or not isinstance(corruption_number,
                                                             (int, np.integer)):
        raise InvalidParameterError(
            f"corruption_number={corruption_number!r} is not valid; valid: 0-18"
        )
    if corruption_number == -1:
        raise InvalidParameterError(
            "pass corruption_name= (e.g. 'fog'; faults.get_corruption_names('all')) or "
            "corruption_number= (0-18)"
        )
    if not 0 <= int(corruption_number) < len(CORRUPTIONS):
        raise InvalidParameterError(
            f"corruption_number={corruption_number} is out of range; valid: 0-18 "
            f"({list(CORRUPTIONS)})"
        )
    return CORRUPTIONS[int(corruption_number)]
