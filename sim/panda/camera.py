"""Wrist and overview cameras: rendering, intrinsics, poses (OpenCV axes) and projection.

MuJoCo cameras look along their -z with +y up; f2f reports camera poses in OpenCV axes
(x right, y down, z forward), so ``world_T_cam = [R_mj @ diag(1, -1, -1) | p]``. Pixel
coordinates are (u, v) = (column, row) with the center of pixel (0, 0) at (0, 0).
Depth is MuJoCo's z-depth in meters (distance along the optical axis).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from sim._mujoco import mujoco
from sim.gl import make_renderer
from sim.panda import constants as C
from sim.panda.config import CameraConfig

_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


def intrinsics(height: int, width: int, fovy_deg: float) -> np.ndarray:
    """(3, 3) pinhole K of a MuJoCo camera (square pixels) [px]."""
    f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


def camera_pose(data: mujoco.MjData, cam_id: int) -> np.ndarray:
    """(4, 4) world_T_camera in OpenCV axes for camera ``cam_id`` (after mj_forward)."""
    T = np.eye(4)
    T[:3, :3] = data.cam_xmat[cam_id].reshape(3, 3) @ _MJ_TO_CV
    T[:3, 3] = data.cam_xpos[cam_id]
    return T


def project(K: npt.ArrayLike, world_T_cam: npt.ArrayLike, xyz: npt.ArrayLike) -> np.ndarray:
    """Project world points ``xyz`` ((3,) or (n, 3) [m]) to pixels (u, v): (2,) or (n, 2)."""
    K_ = np.asarray(K, dtype=float)
    T = np.asarray(world_T_cam, dtype=float)
    p = np.asarray(xyz, dtype=float)
    pc = (p.reshape(-1, 3) - T[:3, 3]) @ T[:3, :3]  # R^T (p - t), row-wise
    uv = (pc[:, :2] / pc[:, 2:3]) @ K_[:2, :2].T + K_[:2, 2]
    return uv.reshape(p.shape[:-1] + (2,))


def backproject(K: npt.ArrayLike, world_T_cam: npt.ArrayLike, depth: np.ndarray) -> np.ndarray:
    """World points of every pixel of a z-depth image: (H, W) [m] -> (H, W, 3) [m]."""
    K_ = np.asarray(K, dtype=float)
    T = np.asarray(world_T_cam, dtype=float)
    h, w = depth.shape
    u = (np.arange(w) - K_[0, 2]) / K_[0, 0]
    v = (np.arange(h) - K_[1, 2]) / K_[1, 1]
    z = depth.astype(np.float64)
    pc = np.stack([u[None, :] * z, v[:, None] * z, z], axis=-1)
    return pc @ T[:3, :3].T + T[:3, 3]


def height_map(K: npt.ArrayLike, world_T_cam: npt.ArrayLike, depth: np.ndarray) -> np.ndarray:
    """World z [m] of every pixel of a z-depth image: (H, W) -> (H, W) float32."""
    K_ = np.asarray(K, dtype=float)
    T = np.asarray(world_T_cam, dtype=float)
    h, w = depth.shape
    r = T[2, :3]
    u = ((np.arange(w) - K_[0, 2]) / K_[0, 0] * r[0]).astype(np.float32)
    v = ((np.arange(h) - K_[1, 2]) / K_[1, 1] * r[1]).astype(np.float32)
    ray_z = u[None, :] + v[:, None] + np.float32(r[2])  # world z per unit camera depth
    return depth * ray_z + np.float32(T[2, 3])


def backproject_pixels(
    K: npt.ArrayLike, world_T_cam: npt.ArrayLike, depth: np.ndarray, uv: np.ndarray
) -> np.ndarray:
    """World points (n, 3) [m] of integer pixels ``uv`` ((n, 2) as (u, v)) of a z-depth image."""
    K_ = np.asarray(K, dtype=float)
    T = np.asarray(world_T_cam, dtype=float)
    u, v = uv[:, 0], uv[:, 1]
    z = depth[v, u].astype(np.float64)
    pc = np.stack([(u - K_[0, 2]) / K_[0, 0] * z, (v - K_[1, 2]) / K_[1, 1] * z, z], axis=1)
    return pc @ T[:3, :3].T + T[:3, 3]


class Cameras:
    """One renderer for the scene model's wrist and overview cameras (create once; slow).

    Shadows and reflections are off for every render (dataset cameras).
    """

    def __init__(self, model: mujoco.MjModel, cfg: CameraConfig) -> None:
        self.model = model
        self.cfg = cfg
        self.renderer = make_renderer(model, cfg.height, cfg.width)
        self._overview: mujoco.Renderer | None = None
        self.wrist_id = int(model.camera(C.WRIST_CAMERA).id)
        self.overview_id = int(model.camera(C.OVERVIEW_CAMERA).id)
        self.K = intrinsics(cfg.height, cfg.width, float(model.cam_fovy[self.wrist_id]))
        self._opt = mujoco.MjvOption()

    @staticmethod
    def _no_shadows(r: mujoco.Renderer) -> None:
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False

    def _update(self, r: mujoco.Renderer, data: mujoco.MjData, cam: int) -> None:
        r.update_scene(data, camera=cam, scene_option=self._opt)
        self._no_shadows(r)

    def wrist_rgb(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W, 3) uint8 RGB of the wrist camera."""
        self._update(self.renderer, data, self.wrist_id)
        return self.renderer.render()

    def wrist_depth(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W) float32 z-depth [m] of the wrist camera."""
        r = self.renderer
        r.enable_depth_rendering()
        try:
            self._update(r, data, self.wrist_id)
            return np.asarray(r.render(), dtype=np.float32)
        finally:
            r.disable_depth_rendering()

    def wrist_segmentation(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W) int32 geom id per pixel (-1 background) of the wrist camera."""
        r = self.renderer
        r.enable_segmentation_rendering()
        try:
            self._update(r, data, self.wrist_id)
            seg = r.render()
        finally:
            r.disable_segmentation_rendering()
        ids = seg[..., 0].astype(np.int32)
        ids[seg[..., 1] != int(mujoco.mjtObj.mjOBJ_GEOM)] = -1
        return ids

    def wrist_pose(self, data: mujoco.MjData) -> np.ndarray:
        return camera_pose(data, self.wrist_id)

    def overview_rgb(self, data: mujoco.MjData) -> np.ndarray:
        """(h, w, 3) uint8 RGB of the fixed overview camera."""
        if self._overview is None:
            same = (self.cfg.overview_height, self.cfg.overview_width) == (
                self.cfg.height,
                self.cfg.width,
            )
            self._overview = (
                self.renderer
                if same
                else make_renderer(self.model, self.cfg.overview_height, self.cfg.overview_width)
            )
        self._update(self._overview, data, self.overview_id)
        return self._overview.render()

    def close(self) -> None:
        if self._overview is not None and self._overview is not self.renderer:
            self._overview.close()
        self.renderer.close()
