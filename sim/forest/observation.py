"""One perceived camera frame: :class:`Observation` and :func:`observe`.

:func:`observe` renders the current state through the :class:`~sim.forest.imaging.ImagePipeline`,
estimates depth from motion against the perception buffer and labels perception failure
against the true depth (:mod:`sim.forest.failure`).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import cv2
import numpy as np

from sim._mujoco import mujoco
from sim.forest import failure as F
from sim.forest.camera import CameraPose
from sim.forest.config import FailureConfig
from sim.forest.depth_quality import DepthQuality, quality, sparse_to_map
from sim.forest.imaging import ImagePipeline
from sim.forest.navigation import Navigator, map_as_estimate
from sim.forest.perception import DepthEstimate, DepthFromMotion
from sim.forest.quadrotor import Quadrotor


class Observation(NamedTuple):
    image: np.ndarray  # (h, w, 3) uint8, what the camera delivers (illumination, fault)
    depth: np.ndarray  # (h, w) float32 true z-depth [m]
    pose: CameraPose
    estimate: DepthEstimate  # what the depth-quality label judges
    label: F.FailureLabel
    render_ms: float
    perception_ms: float
    est_depth: np.ndarray | None = None  # (h, w) the planner's depth map (semidense/stereo)
    quality: DepthQuality | None = None  # the planner's depth in its band vs rendered depth


def observe(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    quad: Quadrotor,
    images: ImagePipeline,
    perception: DepthFromMotion,
    rng: np.random.Generator,
    cfg: FailureConfig,
    nav: Navigator | None = None,
) -> Observation:
    """Render, post-process, estimate depth and label failure at the state ``data``.

    With a :class:`~sim.forest.navigation.Navigator`, its depth source estimates this
    frame's depth (the sparse estimator runs only for the ``sparse`` and ``true`` sources),
    the obstacle map fuses it, the depth-quality label judges the planner's depth (the
    sparse estimate for ``true``, as the failure table always has), and ``quality`` is
    measured in the planner's band (:mod:`sim.forest.depth_quality`)."""
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    rgb, depth, pose, render_ms = images.render(data)
    gyro = quad.state(data)[3]
    t = float(data.time)
    img = images.frame(rgb, depth, pose, gyro, t)
    gray_r = None
    if nav is not None and nav.needs_right:
        rgb_r, ms = images.render_right(data)
        render_ms += ms
        gray_r = cv2.cvtColor(images.frame(rgb_r, depth, pose, gyro, t, fault=False),
                              cv2.COLOR_RGB2GRAY)
    t0 = time.perf_counter()
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    if nav is None:
        est = perception.update(gray, pose, rng)
        perception_ms = (time.perf_counter() - t0) * 1e3
        return Observation(img, depth, pose, est, F.label(est, depth, cfg), render_ms,
                           perception_ms)
    sparse = perception.update(gray, pose, rng) if nav.source in ("sparse", "true") else None
    est_depth = nav.estimate(gray, pose, gray_r)
    perception_ms = (time.perf_counter() - t0) * 1e3
    nav.integrate(pose, est_depth, depth, sparse)
    if sparse is not None:
        est = sparse
        planner_depth = depth if nav.source == "true" else sparse_to_map(
            sparse.uv, sparse.depth, depth.shape)
    else:
        assert est_depth is not None
        est = map_as_estimate(est_depth, pose, images.camera.K)
        planner_depth = est_depth
    q = None
    if cfg.band_quality:
        band = nav.band_mask(depth, pose)
        q = quality(planner_depth, depth, band)
    return Observation(img, depth, pose, est, F.label(est, depth, cfg), render_ms,
                       perception_ms, est_depth, q)
