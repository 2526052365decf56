"""Stereo depth: a second camera 12 cm to the right of the first and OpenCV SGBM.

The labelled upper bound of the estimated-depth pipeline (``planner.depth_source="stereo"``):
the MJCF's ``fpv_right`` camera has the orientation of ``fpv`` and sits ``baseline`` along
its +x, so the pair is rectified by construction; ``cv2.StereoSGBM`` (left = fpv) gives
disparity d [px] and z = f * baseline / d. Invalid and uniqueness-rejected pixels, and
depths beyond ``max_depth``, are NaN. Both images go through the same illumination and fault
pipeline (each with its own noise).
"""

from __future__ import annotations

import cv2
import numpy as np

from sim.forest.config import StereoConfig


class StereoDepth:
    def __init__(self, cfg: StereoConfig, K: np.ndarray) -> None:
        self.cfg = cfg
        self.f = float(K[0, 0])
        nd = int(np.ceil(cfg.num_disparities / 16) * 16)
        b = cfg.block_size
        self.sgbm = cv2.StereoSGBM.create(
            minDisparity=0,
            numDisparities=nd,
            blockSize=b,
            P1=8 * b * b,
            P2=32 * b * b,
            disp12MaxDiff=1,
            uniquenessRatio=cfg.uniqueness,
            speckleWindowSize=50,
            speckleRange=2,
            mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
        )

    def depth(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """(h, w) float32 z-depth [m] of the left (fpv) image, NaN where unmatched."""
        disp = self.sgbm.compute(left, right).astype(np.float32) / 16.0
        with np.errstate(divide="ignore"):
            z = self.f * self.cfg.baseline / disp
        bad = (disp <= 0) | ~(z < self.cfg.max_depth)
        if self.cfg.min_texture > 0:
            # SGBM fills textureless patches (sky, distant blur between trunks) with whatever
            # its smoothness term prefers, often a near depth: a false obstacle. No match
            # where the mean horizontal gradient over the block is below min_texture.
            gx = np.abs(cv2.Sobel(left, cv2.CV_32F, 1, 0, ksize=3)) / 8.0
            b = self.cfg.block_size + 2
            bad |= cv2.blur(gx, (b, b)) < self.cfg.min_texture
        z[bad] = np.nan
        return z
