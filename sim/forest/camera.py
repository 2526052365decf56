"""The quadrotor's forward camera: RGB and true z-depth rendering, intrinsics, poses.

Poses are returned in the OpenCV convention (x right, y down, z forward); MuJoCo cameras
look along their -z with +y up, so ``R_cv = R_mj @ diag(1, -1, -1)``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

import sim  # noqa: F401
from sim._mujoco import mujoco
from sim.forest import constants as C
from sim.forest.config import CameraConfig
from sim.forest.forest import Forest, ViewCone, cull
from sim.gl import make_renderer

_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


class CameraPose(NamedTuple):
    """Camera-to-world pose, OpenCV axes."""

    R: np.ndarray  # (3, 3) camera-to-world rotation
    t: np.ndarray  # (3,) camera position in the world [m]


def intrinsics(cfg: CameraConfig) -> np.ndarray:
    """(3, 3) pinhole matrix K for the configured image size and vertical field of view."""
    f = 0.5 * cfg.height / math.tan(math.radians(cfg.fovy) / 2.0)
    # OpenCV puts pixel centres at integers, OpenGL at +0.5: the image centre is at (w-1)/2.
    cx, cy = (cfg.width - 1) / 2.0, (cfg.height - 1) / 2.0
    return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def camera_pose(data: mujoco.MjData, cam_id: int) -> CameraPose:
    R = data.cam_xmat[cam_id].reshape(3, 3) @ _MJ_TO_CV
    return CameraPose(R=R.copy(), t=data.cam_xpos[cam_id].copy())


def backproject(uv1: np.ndarray, z: np.ndarray, Kinv: np.ndarray, pose: CameraPose) -> np.ndarray:
    """World points (n, 3) [m] of homogeneous pixels ``uv1`` (n, 3) at z-depths ``z`` (n,)
    [m] seen from ``pose``; ``Kinv`` the inverse of the pinhole matrix."""
    return ((uv1 @ Kinv.T) @ pose.R.T) * z[:, None] + pose.t


class ForestCamera:
    """Renders the forward camera (culling far forest geoms first)."""

    def __init__(self, forest: Forest, cfg: CameraConfig) -> None:
        self.forest = forest
        self.cfg = cfg
        self.model = forest.model
        self.cam_id = self.model.camera(C.CAMERA).id
        self.model.cam_fovy[self.cam_id] = cfg.fovy
        self.model.vis.quality.offsamples = cfg.antialias  # read when the context is made
        self.renderer = make_renderer(self.model, cfg.height, cfg.width)
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = 1
        self.option.geomgroup[C.GROUP_CULLED] = 0
        self.option.geomgroup[C.GROUP_QUAD] = 0  # the camera does not see its own rotors
        self.K = intrinsics(cfg)
        self.right_id = self.model.camera(C.CAMERA_RIGHT).id
        self.model.cam_fovy[self.right_id] = cfg.fovy
        self.tan_y = math.tan(math.radians(cfg.fovy) / 2.0)
        self.tan_x = self.tan_y * cfg.width / cfg.height

    def pose(self, data: mujoco.MjData) -> CameraPose:
        return camera_pose(data, self.cam_id)

    def render(
        self, data: mujoco.MjData, depth: bool = True, rgb: bool = True
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """RGB (h, w, 3) uint8 and true z-depth (h, w) float32 [m] (None when not asked:
        render only what is needed). Forest geoms beyond the cull distance or out of the
        view of this camera and of ``fpv_right`` (:meth:`render_right` reuses the cull) are
        not drawn."""
        t = data.cam_xpos[self.cam_id]
        # the right camera's view lies within their distance of this one's: a margin
        baseline = float(np.linalg.norm(data.cam_xpos[self.right_id] - t))
        view = ViewCone(data.cam_xmat[self.cam_id].reshape(3, 3) @ _MJ_TO_CV, t,
                        self.tan_x, self.tan_y, margin=0.1 + baseline)
        cull(self.forest, self.model, t, view, data.geom_xpos)
        r = self.renderer
        col = None
        if rgb:
            r.update_scene(data, camera=self.cam_id, scene_option=self.option)
            col = r.render().copy()
        z = None
        if depth:
            r.enable_depth_rendering()
            r.update_scene(data, camera=self.cam_id, scene_option=self.option)
            z = r.render().astype(np.float32)
            r.disable_depth_rendering()
        return col, z

    def render_right(self, data: mujoco.MjData) -> np.ndarray:
        """RGB (h, w, 3) uint8 of the stereo variant's right camera (``fpv_right``); the
        culling of the last :meth:`render` is reused (the cameras are 12 cm apart)."""
        r = self.renderer
        r.update_scene(data, camera=self.right_id, scene_option=self.option)
        return r.render().copy()

    def right_pose(self, data: mujoco.MjData) -> CameraPose:
        return camera_pose(data, self.right_id)

    def close(self) -> None:
        self.renderer.close()
