"""Left-right image statistics for the failure response: which side of the view is free.

The response features (the introspection net's spatial fc7) come from a network trained with
half of every batch mirrored left-right (``TrainConfig.flip``), so they are pushed towards
left-right symmetry and carry little of what separates rotate_left from rotate_right.
:func:`side_features` keeps the direction: differences between the left and right parts of
the thumbnail, so mirroring an image negates them exactly (tested).
"""

from __future__ import annotations

import cv2
import numpy as np

from f2f.errors import InvalidParameterError

SIDE_DIM = 4


def side_features(images: np.ndarray) -> np.ndarray:
    """(n, 4) float32 left-minus-right statistics of RGB thumbnails (n, h, w, 3) uint8.

    The image is cut into four vertical strips; columns: gradient energy (Sobel, gray in
    [0, 1]) of the outer-left minus the outer-right strip, of the inner-left minus the
    inner-right strip, then the same two differences of the mean gray level. Antisymmetric:
    ``side_features(images[:, :, ::-1]) == -side_features(images)``.
    """
    imgs = np.asarray(images)
    if imgs.ndim != 4 or imgs.shape[-1] != 3:
        raise InvalidParameterError(
            f"side_features needs (n, h, w, 3) RGB thumbnails, got shape {imgs.shape}")
    out = np.zeros((len(imgs), SIDE_DIM), np.float32)
    for i, im in enumerate(imgs):
        g = cv2.cvtColor(np.ascontiguousarray(im), cv2.COLOR_RGB2GRAY).astype(np.float32) / 255
        gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, borderType=cv2.BORDER_REFLECT)
        gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, borderType=cv2.BORDER_REFLECT)
        e = gx * gx + gy * gy
        w = g.shape[1]
        q = w // 4  # strips [0, q), [q, w/2), [w/2, w - q), [w - q, w): mirror-paired
        h2 = w // 2
        cols = (slice(0, q), slice(q, h2), slice(w - h2, w - q), slice(w - q, w))
        es = [float(e[:, c].mean()) for c in cols]
        gs = [float(g[:, c].mean()) for c in cols]
        out[i] = (es[0] - es[3], es[1] - es[2], gs[0] - gs[3], gs[1] - gs[2])
    return out
