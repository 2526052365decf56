"""Panda planning: mink IK poses, OMPL by name, bounded solves, time parameterization."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from f2f.errors import InvalidNameError
from sim.errors import PlanningTimeoutError
from sim.panda import planning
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


def _reachable_goal(mp: MotionPlanner) -> np.ndarray:
    """A pose in an empty world that RRTConnect reaches from the look pose in ~10^2 checks."""
    mp.set_world({})
    mp.set_mode(holding=False, ignore=())
    goal = mp.ik(np.array([0.45, -0.2, mp.cfg.scene.table_height + 0.15]),
                 top_down_rotation(0.3), mp.look_q)
    assert goal is not None
    return goal


def _walled(mp: MotionPlanner, passage: float | None) -> tuple[np.ndarray, Any]:
    """A goal (the look pose turned 1.2 rad at joint 1) behind a wall: a slab of joint 1's
    angle declared invalid on top of the real check, with a passage of half-width
    ``passage`` [rad] in joints 2-4 around the look pose (None: no passage, no path)."""
    mp.set_world({})
    mp.set_mode(holding=False, ignore=())
    look = mp.look_q
    goal = look.copy()
    goal[0] += 1.2
    assert mp.valid(goal)
    real = mp._valid_state

    def check(s: Any) -> bool:
        if not real(s):
            return False
        if abs(s[0] - (look[0] + 0.6)) > 0.05:
            return True
        return passage is not None and all(abs(s[j] - look[j]) < passage for j in (1, 2, 3))

    return goal, check


def test_a_stalled_solve_raises_instead_of_reporting_no_path(
    planner: MotionPlanner, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A SIGSTOP mid-solve, simulated: the safety net's clock jumps an hour at every reading.
    # The solve has a path (a quiet machine finds it); the wall clock ending it must not
    # read as "no path" (a plan_failure that depends on the machine), it must raise.
    goal = _reachable_goal(planner)
    now = [0.0]

    def stalled_clock() -> float:
        now[0] += 3600.0
        return now[0]

    monkeypatch.setattr(planning, "_clock", stalled_clock)
    with pytest.raises(PlanningTimeoutError, match=r"planner\.solve_time=60 s .*rerun the same "
                       "command to resume") as e:
        planner._solve(planner.look_q, goal, seed=5)
    assert "\n" not in str(e.value)


def test_a_slow_machine_finds_the_same_path(planner: MotionPlanner) -> None:
    # A search of ~3600 checks over many RRTConnect iterations, each check slowed so that the
    # search takes ~1.5 s of real time: more than the old 1 s wall-clock bound, which ended it
    # without a path (a plan_failure a fast machine does not have). With the default config
    # only the check budget decides: the same path as at full speed.
    goal, check = _walled(planner, passage=0.1)
    cfg = planner.pcfg
    planner._valid_state = check  # type: ignore[method-assign]
    planner.pcfg = replace(cfg, simplify=False)  # count the search's checks alone
    try:
        c0 = planner.n_checks
        planner._solve(planner.look_q, goal, seed=7)
        search = planner.n_checks - c0
        planner.pcfg = cfg
        fast = planner._solve(planner.look_q, goal, seed=7)
        calls = [0]

        def slow(s: Any) -> bool:
            calls[0] += 1
            if calls[0] <= search:  # the search, not the shortcutting after it
                time.sleep(1.5 / search)
            return check(s)

        planner._valid_state = slow  # type: ignore[method-assign]
        t0 = time.perf_counter()
        slowed = planner._solve(planner.look_q, goal, seed=7)
        wall = time.perf_counter() - t0
    finally:
        del planner._valid_state
        planner.pcfg = cfg
    assert fast is not None and slowed is not None and np.array_equal(slowed, fast)
    assert search > 1000 and wall > 1.5


def test_the_check_budget_ends_a_solve_without_a_path(planner: MotionPlanner) -> None:
    # No passage through the wall: no path exists, only a bound can end the solve, and the
    # budget does: None (a plan_failure), just past the budget, however fast the machine.
    goal, check = _walled(planner, passage=None)
    budget = 3000
    cfg = planner.pcfg
    planner._valid_state = check  # type: ignore[method-assign]
    planner.pcfg = replace(cfg, max_validity_checks=budget)
    try:
        c0 = planner.n_checks
        assert planner._solve(planner.look_q, goal, seed=5) is None
        used = planner.n_checks - c0
    finally:
        del planner._valid_state
        planner.pcfg = cfg
    assert budget < used < budget + 200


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
