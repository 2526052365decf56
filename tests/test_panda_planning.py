"""Panda planning: mink IK poses, OMPL by name, bounded solves, time parameterization."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from f2f.errors import InvalidNameError
from sim.panda.config import PandaConfig
from sim.panda.kinematics import tcp_position
from sim.panda.planning import (
    MotionPlanner,
    Segment,
    grasp_yaw,
    time_parameterize,
    top_down_rotation,
)
from sim.panda.scene import build_robot_model


@pytest.fixture(scope="module")
def planner() -> MotionPlanner:
    cfg = PandaConfig()
    return MotionPlanner(build_robot_model(cfg), cfg)


def test_look_pose_points_the_camera_down(planner: MotionPlanner) -> None:
    import mujoco

    d = planner.ik_data
    d.qpos[:7] = planner.look_q
    mujoco.mj_kinematics(planner.model, d)
    mujoco.mj_camlight(planner.model, d)
    cam = planner.model.camera("wrist").id
    cfg = planner.cfg
    np.testing.assert_allclose(d.cam_xpos[cam][:2], cfg.camera.look_xy, atol=1e-3)
    assert d.cam_xpos[cam][2] == pytest.approx(
        cfg.scene.table_height + cfg.camera.look_height, abs=1e-3
    )
    optical_axis = -d.cam_xmat[cam].reshape(3, 3)[:, 2]  # MuJoCo cameras look along -z
    np.testing.assert_allclose(optical_axis, [0, 0, -1], atol=1e-3)


@pytest.mark.parametrize("yaw", [-0.7, 0.0, 0.4])
def test_top_down_ik_reaches_pose(planner: MotionPlanner, yaw: float) -> None:
    target = np.array([0.55, 0.1, planner.cfg.scene.table_height + 0.05])
    rot = top_down_rotation(grasp_yaw(yaw))
    q = planner.ik(target, rot, planner.look_q)
    assert q is not None
    np.testing.assert_allclose(tcp_position(q), target, atol=1e-3)
    assert np.all(q >= planner.lo) and np.all(q <= planner.hi)


def test_grasp_yaw_is_a_cube_symmetry_near_reference() -> None:
    for cube_yaw in np.linspace(-np.pi / 4, np.pi / 4, 9):
        a = grasp_yaw(cube_yaw, reference=0.0)
        k = (a - cube_yaw) / (np.pi / 2)
        assert abs(k - round(k)) < 1e-9 and abs(a) <= np.pi / 4 + 1e-9


def test_unreachable_pose_is_none(planner: MotionPlanner) -> None:
    assert planner.ik(np.array([2.0, 0.0, 0.5]), top_down_rotation(0.0), planner.look_q) is None


def test_unknown_planner_name_lists_valid_ones() -> None:
    cfg = PandaConfig()
    cfg = replace(cfg, planner=replace(cfg.planner, name="RRTMagic"))
    with pytest.raises(InvalidNameError, match="RRTConnect"):
        MotionPlanner(build_robot_model(cfg), cfg)


@pytest.mark.parametrize("name", ["RRTConnect", "RRT"])
def test_planner_by_name_finds_valid_path(name: str) -> None:
    cfg = PandaConfig()
    cfg = replace(cfg, planner=replace(cfg.planner, name=name))
    mp = MotionPlanner(build_robot_model(cfg), cfg)
    mp.set_world({})
    mp.set_mode(holding=False, ignore=())
    goal = mp.ik(
        np.array([0.45, -0.2, cfg.scene.table_height + 0.15]), top_down_rotation(0.3), mp.look_q
    )
    assert goal is not None
    path = mp._solve(mp.look_q, goal, seed=5)
    assert path is not None
    np.testing.assert_allclose(path[0], mp.look_q)
    np.testing.assert_allclose(path[-1], goal, atol=1e-9)
    assert all(mp.valid(q) for q in path)


def test_time_parameterization_respects_limits() -> None:
    cfg = PandaConfig().planner
    a, b = np.zeros(7), np.full(7, 0.8)
    segs = [
        Segment("move", np.linspace(a, b, 5), 0),
        Segment("close", b[None], 1, dwell=0.25),
        Segment("slow", np.linspace(b, a, 3), 1, speed_scale=0.5),
    ]
    q, t, g = time_parameterize(segs, cfg)
    assert len(q) == len(t) == len(g)
    assert np.all(np.diff(t) >= 0)
    dt = np.diff(t)
    moving = dt > 1e-9
    speed = np.max(np.abs(np.diff(q, axis=0))[moving], axis=1) / dt[moving]
    assert speed.max() <= cfg.max_joint_speed * 1.001
    assert np.max(np.abs(np.diff(q, axis=0)), axis=1).max() <= cfg.waypoint_step + 1e-12
    assert g[0] == 0 and g[-1] == 1
