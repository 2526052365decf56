"""The camera's image pipeline: render RGB and true depth, then the illumination model, then
the caller's camera fault at the stream time.

:class:`ImagePipeline` turns a MuJoCo state into the frame the camera delivers. The
illumination model (:mod:`sim.forest.illumination`) draws from the flight's generator, so a
pipeline shares the flight's ``rng``; the fault is the flight's ``frame_transform``
(:mod:`sim.forest.transform`; ``sim`` builds none).
"""

from __future__ import annotations

import time

import numpy as np

from sim._mujoco import mujoco
from sim.forest.camera import CameraPose, ForestCamera
from sim.forest.config import IlluminationConfig
from sim.forest.illumination import (
    StandLight,
    apply_illumination,
    reads_depth,
    sun_pixel,
    sun_visibility,
)
from sim.forest.transform import FrameTransform


class ImagePipeline:
    """Render, illuminate and fault one camera frame (see module docstring)."""

    def __init__(
        self,
        camera: ForestCamera,
        cfg: IlluminationConfig,
        to_sun: np.ndarray,
        far: float,
        rng: np.random.Generator,
        frame_transform: FrameTransform | None,
        dark_stands: np.ndarray | None = None,
        stand_scale: float = 1.0,
    ) -> None:
        """``to_sun``: (3,) unit vector towards the sun (world); ``far``: the far clip [m];
        ``dark_stands`` (k, 3): x, y, radius [m] of stands whose light is ``stand_scale``
        (:class:`~sim.forest.illumination.StandLight`; their frames need the depth)."""
        self.camera = camera
        self.cfg = cfg
        self.to_sun = to_sun
        self.far = far
        self.rng = rng
        self.frame_transform = frame_transform
        self.stand_light = (StandLight(dark_stands, stand_scale)
                            if dark_stands is not None and len(dark_stands) else None)

    @property
    def needs_depth(self) -> bool:
        """Whether :meth:`frame` reads the true depth (glare, dark stands)."""
        return reads_depth(self.cfg, self.stand_light is not None)

    def render(
        self, data: mujoco.MjData, rgb: bool = True, depth: bool = True
    ) -> tuple[np.ndarray, np.ndarray, CameraPose, float]:
        """(rgb (h, w, 3) uint8, true z-depth (h, w) [m], camera pose, render time [ms]).

        Render only what is needed: ``rgb=False`` or ``depth=False`` skips that pass (on
        Mesa llvmpipe at 320x240 the colour pass costs ~23 ms, the depth pass ~7 ms; they
        cannot share one pass: MuJoCo's depth read after a colour render is not the depth
        pass's) and returns an empty array, (0, 0, 3) or (0, 0), in its place."""
        t0 = time.perf_counter()
        col, z = self.camera.render(data, depth=depth, rgb=rgb)
        col = np.zeros((0, 0, 3), np.uint8) if col is None else col
        z = np.zeros((0, 0), np.float32) if z is None else z
        return col, z, self.camera.pose(data), (time.perf_counter() - t0) * 1e3

    def render_right(self, data: mujoco.MjData) -> tuple[np.ndarray, float]:
        """The stereo right camera's RGB (after :meth:`render`) and its render time [ms]."""
        t0 = time.perf_counter()
        rgb = self.camera.render_right(data)
        return rgb, (time.perf_counter() - t0) * 1e3

    def frame(
        self, rgb: np.ndarray, depth: np.ndarray, pose: CameraPose, gyro: np.ndarray, t: float,
        fault: bool = True,
    ) -> np.ndarray:
        """The camera's frame: illumination effects (sun glare where the sun is visible,
        motion blur from the body rate ``gyro`` [rad/s]), then the fault at stream time
        ``t`` [s] (``fault=False``: none; the stereo right camera has no fault: the faults
        are the fpv camera's)."""
        il = self.cfg
        K = self.camera.K
        px = sun_pixel(pose, K, self.to_sun)
        vis = 0.0  # only glare uses how much of the sun is in view (and needs the depth)
        if px is not None and (il.bloom > 0 or il.veil > 0):
            vis = sun_visibility(depth, px, self.far, radius=int(0.08 * depth.shape[1]))
        f = K[0, 0]
        motion = (f * gyro[2] * il.exposure_s, f * gyro[1] * il.exposure_s)
        irr, gain = None, 1.0
        if self.stand_light is not None:
            irr, gain = self.stand_light(depth, pose, K, self.far)
        img = apply_illumination(rgb, il, self.rng, sun_px=px, sun_visible=vis, motion_px=motion,
                                 irradiance=irr, auto_gain=gain)
        if self.frame_transform is None or not fault:
            return img
        return np.asarray(self.frame_transform(img, t), np.uint8)
