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
from sim.forest.imaging import ImagePipeline
from sim.forest.perception import DepthEstimate, DepthFromMotion
from sim.forest.quadrotor import Quadrotor


class Observation(NamedTuple):
    image: np.ndarray  # (h, w, 3) uint8, what the camera delivers (illumination, fault)
    depth: np.ndarray  # (h, w) float32 true z-depth [m]
    pose: CameraPose
    estimate: DepthEstimate
    label: F.FailureLabel
    render_ms: float
    perception_ms: float


def observe(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    quad: Quadrotor,
    images: ImagePipeline,
    perception: DepthFromMotion,
    rng: np.random.Generator,
    cfg: FailureConfig,
) -> Observation:
    """Render, post-process, estimate depth and label failure at the state ``data``."""
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    rgb, depth, pose, render_ms = images.render(data)
    gyro = quad.state(data)[3]
    img = images.frame(rgb, depth, pose, gyro, float(data.time))
    t0 = time.perf_counter()
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    est = perception.update(gray, pose, rng)
    perception_ms = (time.perf_counter() - t0) * 1e3
    lab = F.label(est, depth, cfg)
    return Observation(img, depth, pose, est, lab, render_ms, perception_ms)
