"""Waypoints2Img: projection of known 3D points, dot images, FK of the planned joints."""

from __future__ import annotations

import numpy as np
import pytest

from datagen.errors import DatasetError
from learn.synthetic import camera, fake_fk
from learn.waypoints2img import action_points_world, dot_image, ik_row, project_points

NAMES = ["pregrasp", "grasp", "lift", "preplace", "place"]


def test_known_point_lands_on_known_pixel() -> None:
    k, pose = camera()  # top-down camera 0.8 m above the table, f = 500 px
    uv = project_points([[0.1, 0.05, 0.0]], k, pose)
    # camera frame: x = 0.1, y = -0.05, z = 0.8 -> u = 500*0.1/0.8 + 320, v = -500*0.05/0.8 + 240
    np.testing.assert_allclose(uv, [[382.5, 208.75]], atol=1e-9)


def test_projection_of_points_in_a_rotated_camera() -> None:
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))  # a proper rotation
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = q, [0.3, -0.2, 1.1]
    k = np.array([[600.0, 0, 310], [0, 610.0, 250], [0, 0, 1]])
    p_cam = np.array([[0.05, -0.1, 0.7], [0.0, 0.0, 2.0]])
    p_world = p_cam @ q.T + pose[:3, 3]
    uv = project_points(p_world, k, pose)
    expect = np.stack([600 * p_cam[:, 0] / p_cam[:, 2] + 310,
                       610 * p_cam[:, 1] / p_cam[:, 2] + 250], 1)
    np.testing.assert_allclose(uv, expect, atol=1e-8)
    behind = project_points(pose[:3, 3] - q[:, 2], k, pose)  # 1 m behind the camera
    assert np.isnan(behind).all()


def test_dot_image_square_at_raw_and_half_resolution() -> None:
    full = dot_image([100.0, 50.0])  # 480x640
    rows, cols = np.nonzero(full)
    assert full.shape == (480, 640) and full.sum() == 100  # 10x10 px
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (45, 54, 95, 104)
    half = dot_image([100.0, 50.0], height=240, width=320)
    rows, cols = np.nonzero(half)
    assert half.sum() == 25 and abs(rows.mean() - 25) <= 0.5 and abs(cols.mean() - 50) <= 0.5
    assert dot_image([np.nan, 3.0]).sum() == 0
    assert dot_image([-50.0, -50.0]).sum() == 0  # wholly outside
    edge = dot_image([1.0, 1.0])
    assert 0 < edge.sum() < 100  # clipped at the border


def test_action_points_use_grasp_and_place_rows() -> None:
    ik = np.zeros((5, 7))
    ik[1, :3] = [0.1, 0.2, 0.3]
    ik[4, :3] = [-0.1, 0.0, 0.05]
    ik[0, :3] = [9, 9, 9]  # pregrasp: must not be used
    xyz = action_points_world(ik, NAMES, fk=fake_fk)
    np.testing.assert_allclose(xyz, [[0.1, 0.2, 0.3], [-0.1, 0.0, 0.05]])
    ik[4] = np.nan  # unsolved place
    assert np.isnan(action_points_world(ik, NAMES, fk=fake_fk)[1]).all()
    with pytest.raises(DatasetError, match="grasp"):
        ik_row(["a", "b"], "grasp")


def test_panda_forward_kinematics_is_used_by_default() -> None:
    kin = pytest.importorskip("sim.panda.kinematics")
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.78])
    ik = np.tile(q, (5, 1))
    xyz = action_points_world(ik, NAMES)
    np.testing.assert_allclose(xyz[0], kin.tcp_position(q), atol=1e-12)
