"""Waypoints2Img: planned pick and place actions as dot images from the wrist camera's view.

The paper (Sec. III-B) turns the planned joint configurations into end-effector positions
with forward kinematics, projects them into the wrist image with the camera's intrinsics and
pose, and draws each as a 10x10 px white square on a black 480x640 image. Two 1-channel
images come out: one for the pick point, one for the place point (NOTES: the released
model has a branch for each).

Usage::

    from learn.waypoints2img import action_points_world, project_points, dot_image
    xyz = action_points_world(ik_targets, names)           # (2,3) world [m], FK of grasp/place
    uv = project_points(xyz, camera_K, camera_pose)        # (2,2) pixels (u, v), NaN if behind
    pick = dot_image(uv[0], height=240, width=320)         # (240,320) float32 in {0,1}
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from datagen.errors import DatasetError
from f2f.errors import InvalidParameterError
from learn.constants import DOT_SIZE_RAW, IK_GRASP, IK_PLACE, RAW_HEIGHT, RAW_WIDTH

FKFunction = Callable[[np.ndarray], np.ndarray]  # qpos (7,) [rad] -> tcp position (3,) [m]


def default_fk(table_height: float | None = None) -> FKFunction:
    """The Panda's forward kinematics: ``sim.panda.kinematics.tcp_position``.

    ``table_height`` [m]: world z of the arm base, as the generating scene had it (the
    dataset's root ``config`` attribute); None: the simulator's default.

    Raises:
        DatasetError: when the Panda kinematics module is not installed in this tree.
    """
    try:
        from sim.panda.kinematics import tcp_position
    except ImportError as e:  # the Panda package provides it; say how to work without it
        raise DatasetError(
            "Waypoints2Img needs sim.panda.kinematics.tcp_position (forward kinematics) and "
            f"it could not be imported ({e}); update the tree, or build the dataset with "
            "point_source='xyz' to use the file's pick_xyz/place_xyz columns instead"
        ) from e
    if table_height is None:
        return tcp_position  # type: ignore[no-any-return]
    th = float(table_height)
    return lambda q: tcp_position(q, table_height=th)  # type: ignore[no-any-return]


def ik_row(names: Sequence[str], name: str) -> int:
    """Index of ``name`` in the ``ik_targets`` attribute ``names`` (clear error if absent)."""
    names = [str(n) for n in names]
    if name not in names:
        raise DatasetError(
            f"ik_targets has no row {name!r}; its 'names' attribute lists {names}; "
            "regenerate the dataset with the docs/dataset.md layout"
        )
    return names.index(name)


def action_points_world(
    ik_targets: npt.ArrayLike, names: Sequence[str], fk: FKFunction | None = None
) -> np.ndarray:
    """End-effector positions of the planned grasp and place configurations.

    Args:
        ik_targets: (5,7) IK joint solutions [rad] of one sample.
        names: the rows' names (the dataset attribute ``ik_targets.names``).
        fk: qpos (7,) -> tcp position (3,); defaults to the Panda's :func:`default_fk`.

    Returns:
        (2,3) world positions [m]: row 0 the pick (grasp) point, row 1 the place point;
        a row is NaN when its joint configuration is not finite (planning failed).
    """
    q = np.asarray(ik_targets, dtype=np.float64)
    fk = fk or default_fk()
    out = np.full((2, 3), np.nan)
    for i, name in enumerate((IK_GRASP, IK_PLACE)):
        qi = q[ik_row(names, name)]
        if np.all(np.isfinite(qi)) and np.any(qi != 0.0):
            out[i] = np.asarray(fk(qi), dtype=np.float64).reshape(3)
    return out


def project_points(
    xyz_world: npt.ArrayLike, camera_k: npt.ArrayLike, world_t_camera: npt.ArrayLike
) -> np.ndarray:
    """Pinhole projection of world points into the image (OpenCV camera axes).

    Args:
        xyz_world: (n,3) points, world frame [m].
        camera_k: (3,3) intrinsics [px].
        world_t_camera: (4,4) camera pose in the world (x right, y down, z forward).

    Returns:
        (n,2) pixel coordinates (u, v) [px]; NaN for points behind the camera or not finite.
    """
    p = np.atleast_2d(np.asarray(xyz_world, dtype=np.float64))
    k = np.asarray(camera_k, dtype=np.float64)
    t = np.asarray(world_t_camera, dtype=np.float64)
    if p.shape[-1] != 3 or k.shape != (3, 3) or t.shape != (4, 4):
        raise InvalidParameterError(
            f"project_points wants (n,3) points, (3,3) K and (4,4) pose; got {p.shape}, "
            f"{k.shape}, {t.shape}"
        )
    r, c = t[:3, :3], t[:3, 3]
    p_cam = (p - c) @ r  # = R^T (p - c) for each row: camera-frame coordinates
    uvw = p_cam @ k.T
    z = p_cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = uvw[:, :2] / uvw[:, 2:3]
    bad = ~(np.isfinite(uv).all(axis=1) & (z > 1e-6))
    uv[bad] = np.nan
    return uv


def dot_image(
    uv: npt.ArrayLike,
    height: int = RAW_HEIGHT,
    width: int = RAW_WIDTH,
    dot_size_raw: int = DOT_SIZE_RAW,
    raw_height: int = RAW_HEIGHT,
) -> np.ndarray:
    """A black 1-channel image with a white square at pixel ``uv`` of the raw image.

    ``uv`` is in raw-image pixels (480x640); the image and the square are scaled together to
    ``height`` x ``width`` (a 10 px square at 480x640 is 5 px at 240x320). A NaN ``uv`` or one
    whose square falls wholly outside gives an all-black image.

    Returns:
        (height, width) float32 with values in {0, 1}.
    """
    img = np.zeros((height, width), dtype=np.float32)
    u, v = (float(a) for a in np.asarray(uv, dtype=np.float64).reshape(2))
    if not (np.isfinite(u) and np.isfinite(v)):
        return img
    s = height / raw_height  # the same scale on both axes (4:3 kept)
    half = dot_size_raw * s / 2.0
    u0, v0 = int(np.floor(u * s - half + 0.5)), int(np.floor(v * s - half + 0.5))
    side = max(1, int(round(dot_size_raw * s)))
    r0, r1 = max(v0, 0), min(v0 + side, height)
    c0, c1 = max(u0, 0), min(u0 + side, width)
    if r0 < r1 and c0 < c1:
        img[r0:r1, c0:c1] = 1.0
    return img
