"""The recovery probe: judge perception at a state as the flight would.

Hovering gives no parallax (the vehicle's own motion cannot judge the view), so
:func:`probe` pairs the current view with one rendered ``baseline`` meters ahead along the
heading, in a second ``MjData``, estimates depth from the pair and labels it against the
true depth of the view ahead. The view ahead gets the fault ``baseline / speed`` seconds
later in the stream, so that it gets its own noise.

The current view's true depth is only read by glare (how much of the sun is in view) and by
a consumer of the probe's observation that reads ``depth`` (a video's overlay): with
``depth=False`` and no glare it is not rendered (``depth`` of the observation is then
(0, 0)). The image and label are the same: a render's output can depend on the scene's
previous update (observed with shadows: docs/paper2.md, "Rendering history"), but the pass
left out views the same state as the colour pass before it, so every render that is made
follows the same view as before.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from sim._mujoco import mujoco
from sim.forest import failure as F
from sim.forest.config import FailureConfig
from sim.forest.imaging import ImagePipeline
from sim.forest.observation import Observation, render
from sim.forest.perception import DepthFromMotion
from sim.forest.quadrotor import Quadrotor, yaw_of


def probe(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    probe_data: mujoco.MjData,
    quad: Quadrotor,
    images: ImagePipeline,
    perception: DepthFromMotion,
    rng: np.random.Generator,
    cfg: FailureConfig,
    baseline: float,
    speed: float,
    depth: bool = True,
) -> tuple[F.FailureLabel, Observation]:
    """(label, observation of the current view) at ``data``; ``probe_data`` is scratch.

    ``baseline`` [m]: how far ahead the second view is; ``speed`` [m/s]: the flight speed
    that puts it ``baseline / speed`` later in the fault stream. ``depth`` False: the
    observation's ``depth`` is not needed (module doc): one depth render less.
    """
    want_depth = depth or images.needs_depth  # glare, dark stands read it (ImagePipeline.frame)
    r = render(model, data, quad, images, needs=(True, want_depth))
    rgb, z, pose, render_ms, gyro = r.rgb, r.depth, r.pose, r.render_ms, r.gyro
    state = quad.state(data)
    img = images.frame(rgb, z, pose, gyro, float(data.time))
    pd = probe_data
    pd.qpos[:] = data.qpos
    yaw = yaw_of(state[2])
    pd.qpos[quad.qadr : quad.qadr + 2] += baseline * np.array([math.cos(yaw), math.sin(yaw)])
    r2 = render(model, pd, quad, images)
    rgb2, depth2, pose2 = r2.rgb, r2.depth, r2.pose
    img2 = images.frame(rgb2, depth2, pose2, gyro, float(data.time) + baseline / speed)
    t0 = time.perf_counter()
    g1 = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    g2 = cv2.cvtColor(img2, cv2.COLOR_RGB2GRAY)
    est = perception.pair(g1, pose, g2, pose2, rng=rng)
    perception_ms = (time.perf_counter() - t0) * 1e3
    lab = F.label(est, depth2, cfg)
    return lab, Observation(img, z, pose, est, lab, render_ms, perception_ms)
