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
from sim.forest.config import FailureConfig, SimConfig
from sim.forest.depth_quality import DepthQuality, quality, sparse_to_map
from sim.forest.illumination import reads_depth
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
    render_cpu_ms: float = 0.0  # render_ms in the process's CPU time (render threads too)
    perception_cpu_ms: float = 0.0


def render_needs(cfg: SimConfig, nav: Navigator | None, video: bool = False) -> tuple[bool, bool]:
    """(colour, depth): the passes a frame must render for its consumers.

    Colour: every depth source but ``true`` estimates from it; the depth-quality label's
    sparse estimate and a video need it. Rendered depth: the ``true`` source flies on it;
    the depth-quality label, the band quality, the trajectory label's truth map, glare
    (how much of the sun is in view), dark stands (where their light falls) and a video's
    overlay judge against it. With every
    label off (``failure.depth_label``, ``band_quality``, ``trajectory_label``) a true-depth
    flight renders depth alone and a monocular or stereo one colour alone."""
    if nav is None:
        return True, True
    fc, il = cfg.failure, cfg.illumination
    rgb = nav.source != "true" or fc.depth_label or video
    depth = (nav.source == "true" or fc.depth_label or fc.band_quality or nav.truth is not None
             or reads_depth(il, cfg.forest.stands == "dark") or video)
    return rgb, depth


UNLABELLED = F.FailureLabel(False, float("nan"), float("nan"), 0, "")  # depth_label off


def map_label(est_depth: np.ndarray, depth: np.ndarray, pose: CameraPose, K: np.ndarray,
              cfg: FailureConfig) -> tuple[DepthEstimate, F.FailureLabel]:
    """The depth-quality label of a dense depth map (the semidense and stereo sources'
    estimate, (h, w) [m], NaN where none) against the true z-depth ``depth`` seen from
    ``pose``: (the map as an estimate, its label), as :func:`observe` labels a frame."""
    est = map_as_estimate(est_depth, pose, K)
    return est, F.label(est, depth, cfg)


class Rendered(NamedTuple):
    """One state's render, before the camera's post-processing (:func:`perceive`'s input)."""

    rgb: np.ndarray  # (h, w, 3) uint8 colour render, or (0, 0, 3) when not rendered
    depth: np.ndarray  # (h, w) float32 true z-depth [m], or (0, 0) when not rendered
    pose: CameraPose
    gyro: np.ndarray  # (3,) body angular velocity [rad/s] (the motion blur's)
    t: float  # stream time [s] (the camera fault's)
    rgb_right: np.ndarray | None  # the stereo right camera's colour render (else None)
    render_ms: float
    render_cpu_ms: float = 0.0  # the process's CPU time of the render [ms]


def render(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    quad: Quadrotor,
    images: ImagePipeline,
    right: bool = False,
    needs: tuple[bool, bool] = (True, True),
) -> Rendered:
    """Render the state ``data``: the passes ``needs`` (colour, depth) and, with ``right``,
    the stereo right camera's colour."""
    c0 = time.process_time()
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    rgb, depth, pose, render_ms = images.render(data, rgb=needs[0], depth=needs[1])
    rgb_r = None
    if right:
        rgb_r, ms = images.render_right(data)
        render_ms += ms
    return Rendered(rgb, depth, pose, quad.state(data)[3], float(data.time), rgb_r, render_ms,
                    (time.process_time() - c0) * 1e3)


def observe(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    quad: Quadrotor,
    images: ImagePipeline,
    perception: DepthFromMotion,
    rng: np.random.Generator,
    cfg: FailureConfig,
    nav: Navigator | None = None,
    needs: tuple[bool, bool] = (True, True),
) -> Observation:
    """Render, post-process, estimate depth and label failure at the state ``data``:
    :func:`render`, then :func:`perceive`."""
    r = render(model, data, quad, images, nav is not None and nav.needs_right, needs)
    return perceive(r, images, perception, rng, cfg, nav, needs)


def perceive(
    r: Rendered,
    images: ImagePipeline,
    perception: DepthFromMotion,
    rng: np.random.Generator,
    cfg: FailureConfig,
    nav: Navigator | None = None,
    needs: tuple[bool, bool] = (True, True),
) -> Observation:
    """Post-process a render, estimate depth and label failure.

    With a :class:`~sim.forest.navigation.Navigator`, its depth source estimates this
    frame's depth (the sparse estimator runs only for the ``sparse`` and ``true`` sources),
    the obstacle map fuses it, the depth-quality label judges the planner's depth (the
    sparse estimate for ``true``, as the failure table always has), and ``quality`` is
    measured in the planner's band (:mod:`sim.forest.depth_quality`). ``needs``: (colour,
    depth) to render (:func:`render_needs`); a pass not rendered leaves an empty array in
    ``image`` or ``depth``, and with ``cfg.depth_label`` off the label is ``UNLABELLED`` and
    ``estimate`` empty (the true source's sparse estimator does not run). ``images`` gives
    the illumination and the fault; the render may come from another pipeline's scene (the
    paired label table judges every condition's perception on one shared render)."""
    rgb, depth, pose, gyro, t = r.rgb, r.depth, r.pose, r.gyro, r.t
    render_ms = r.render_ms
    img = images.frame(rgb, depth, pose, gyro, t) if needs[0] else rgb
    gray_r = None
    if nav is not None and nav.needs_right:
        assert r.rgb_right is not None, "the stereo source needs the right camera's render"
        gray_r = cv2.cvtColor(images.frame(r.rgb_right, depth, pose, gyro, t, fault=False),
                              cv2.COLOR_RGB2GRAY)
    t0, c0 = time.perf_counter(), time.process_time()
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if needs[0] else img
    if nav is None:
        est = perception.update(gray, pose, rng)
        perception_ms = (time.perf_counter() - t0) * 1e3
        return Observation(img, depth, pose, est, F.label(est, depth, cfg), render_ms,
                           perception_ms, render_cpu_ms=r.render_cpu_ms,
                           perception_cpu_ms=(time.process_time() - c0) * 1e3)
    sparse = None
    if nav.source == "sparse" or (nav.source == "true" and cfg.depth_label):
        sparse = perception.update(gray, pose, rng)
    est_depth = nav.estimate(gray, pose, gray_r)
    perception_ms = (time.perf_counter() - t0) * 1e3
    perception_cpu_ms = (time.process_time() - c0) * 1e3
    nav.integrate(pose, est_depth, depth, sparse)
    if not cfg.depth_label:
        est, lab = DepthEstimate.empty(), UNLABELLED
    elif sparse is not None:
        est = sparse
        lab = F.label(est, depth, cfg)
    else:
        assert est_depth is not None
        est, lab = map_label(est_depth, depth, pose, images.camera.K, cfg)
    q = None
    if cfg.band_quality:
        if nav.source == "true":
            planner_depth = depth
        elif nav.source == "sparse":
            assert sparse is not None
            planner_depth = sparse_to_map(sparse.uv, sparse.depth, depth.shape)
        else:
            assert est_depth is not None
            planner_depth = est_depth
        band = nav.band_mask(depth, pose)
        q = quality(planner_depth, depth, band)
    return Observation(img, depth, pose, est, lab, render_ms, perception_ms, est_depth, q,
                       r.render_cpu_ms, perception_cpu_ms)
