"""Grasp/place poses by mink IK and collision-free joint paths by OMPL.

Everything here is a function of the detections (and of the seed), never of simulator
ground truth: the planning world is the robot-only model with inflated obstacle proxies
placed at the *detected* cubes and cylinders (a missed object is not an obstacle).

Round plan (segments, in order):
  look -> pregrasp   free space, OMPL (planner by name, default RRTConnect)
  pregrasp -> grasp  straight (joint interpolation between IK solutions), checked against
                     the obstacles but not the table (support surface: the detected grasp
                     height is trusted, so a too-low detection hits the table)
  close gripper      dwell
  grasp -> lift      straight, held cube attached (table allowed, as for the approach)
  lift -> preplace   free space, OMPL, held cube attached, target-cube proxy removed
  preplace -> place  straight, held cube attached, target-cylinder proxy removed
  open gripper       dwell
  place -> retreat   straight (the place path reversed)

A solve's outcome is decided by a count of validity checks alone
(``PlannerConfig.max_validity_checks``): no path within it is a plan_failure, the same on
any machine at any load. Wall time (``PlannerConfig.solve_time``, 60 s) is only a safety net
for a hung or stalled process: a solve it ends raises :class:`PlanningTimeoutError` instead
of reporting no path, so the sample is not written and a resumed job makes it again. OMPL
is reseeded (``ou.RNG.setSeed``) before every solve from the episode's generator and a fresh
``SimpleSetup`` is built, so a seed reproduces its path in any process regardless of what
ran before.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import mink
import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from sim._mujoco import mujoco
from sim.errors import InvalidNameError, InvalidParameterError, PlanningTimeoutError
from sim.panda import constants as C
from sim.panda.config import ExecutorConfig, PandaConfig, PlannerConfig
from sim.panda.perception import cube_found, cylinder_found
from sim.panda.scene import PROXY_CONAFFINITY, PROXY_CONTYPE, ROBOT_CONAFFINITY, ROBOT_CONTYPE
from sim.panda.types import Detection

log = logging.getLogger(__name__)
ou.setLogLevel(ou.LOG_NONE)  # OMPL reports every reseed as an error; the reseed is intended

IK_NAMES = C.IK_NAMES  # re-exported for callers of sim.panda.planning
# Arm pose the posture task pulls toward (Franka "ready", hand turned by the look yaw).
READY_Q = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
LOOK_HAND_YAW = 0.0  # [rad] finger-closing axis (hand y) along world +x at the look pose
_clock = time.monotonic  # [s] the safety net's clock (a test stalls it without sleeping)


@dataclass(frozen=True)
class Segment:
    name: str
    path: np.ndarray  # (k, 7) joint waypoints [rad], k >= 1 (k == 1: dwell)
    gripper: int  # 0 open / 1 closed during the segment
    speed_scale: float = 1.0  # [-] fraction of the free-space joint speed
    dwell: float = 0.0  # [s] hold time (gripper segments)


@dataclass
class RoundPlan:
    ok: bool
    reason: str  # "" when ok
    ik_targets: np.ndarray  # (5, 7) [rad], NaN rows if unsolved
    grasp_yaw: float  # [rad] finger-closing axis yaw in world
    segments: list[Segment] = field(default_factory=list)
    solve_stats: dict[str, float] = field(default_factory=dict)


def top_down_rotation(yaw: float) -> np.ndarray:
    """(3, 3) world_R_tcp: approach (tcp z) straight down, finger axis (tcp y) at ``yaw``."""
    y = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    return np.stack([np.cross(y, z), y, z], axis=1)


def grasp_yaw(cube_yaw: float, reference: float = LOOK_HAND_YAW) -> float:
    """The finger-axis yaw among ``cube_yaw + k pi/2`` closest to ``reference`` [rad]."""
    k = np.round((reference - cube_yaw) / (np.pi / 2))
    return float(cube_yaw + k * np.pi / 2)


def pick_place_points(det: Detection, cfg: PandaConfig) -> tuple[np.ndarray, np.ndarray]:
    """TCP grasp point and TCP release point (3,) [m] from a detection (NaN where missed)."""
    p, sc = cfg.planner, cfg.scene
    grasp = det.cube_xyz - np.array([0.0, 0.0, p.grasp_depth])
    place = det.cylinder_xyz + np.array(
        [0.0, 0.0, p.place_clearance + sc.cube_size - p.grasp_depth]
    )
    return grasp, place


class MotionPlanner:
    """IK and OMPL planning on the robot-only model; build once, reuse for every episode."""

    def __init__(self, model: mujoco.MjModel, cfg: PandaConfig) -> None:
        self.cfg = cfg
        self.pcfg: PlannerConfig = cfg.planner
        self.model = model
        self.data = mujoco.MjData(model)
        self.ik_data = mujoco.MjData(model)
        self.tcp = int(model.site(C.TCP_SITE).id)
        self.arm_qadr = np.array([int(model.joint(j).qposadr[0]) for j in C.ARM_JOINTS])
        self.finger_qadr = np.array([int(model.joint(j).qposadr[0]) for j in C.FINGER_JOINTS])
        self.lo = np.array([model.joint(j).range[0] for j in C.ARM_JOINTS])
        self.hi = np.array([model.joint(j).range[1] for j in C.ARM_JOINTS])
        self.colors = [name for name, _ in cfg.scene.rgb]
        self.cube_mocap = {c: int(model.body(C.cube_body(c)).mocapid[0]) for c in self.colors}
        self.cyl_mocap = {c: int(model.body(C.cylinder_body(c)).mocapid[0]) for c in self.colors}
        self.cube_geom = {c: int(model.geom(C.cube_geom(c)).id) for c in self.colors}
        self.cyl_geom = {c: int(model.geom(C.cylinder_geom(c)).id) for c in self.colors}
        self.held_geom = int(model.geom(C.HELD_CUBE_GEOM).id)
        self.table_geom = int(model.geom(C.TABLE_GEOM).id)
        self._table_bits = (
            int(model.geom_contype[self.table_geom]),
            int(model.geom_conaffinity[self.table_geom]),
        )
        if not hasattr(og, self.pcfg.name):
            raise InvalidNameError(
                f"Unknown OMPL planner {self.pcfg.name!r}; use an og class name such as "
                "'RRTConnect', 'RRT', 'RRTstar', 'PRM', 'KPIECE1', 'BITstar'."
            )
        self._planner_cls = getattr(og, self.pcfg.name)
        # mink
        self.ik_cfg = mink.Configuration(model)
        self.frame_task = mink.FrameTask(
            C.TCP_SITE, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1e-3
        )
        self.posture = mink.PostureTask(model, cost=self.pcfg.ik_posture_cost)
        self.limits = [mink.ConfigurationLimit(model)]
        self.n_checks = 0
        self.look_q = self._solve_look_pose()

    # ---------------------------------------------------------------- world model
    def _full_q(self, q7: np.ndarray, finger: float) -> np.ndarray:
        q = np.zeros(self.model.nq)
        q[self.arm_qadr] = q7
        q[self.finger_qadr] = finger
        return q

    def set_world(self, detections: dict[str, Detection | None]) -> None:
        """Put obstacle proxies at the detected objects; missed ones far below the floor."""
        far = np.array([0.0, 0.0, -10.0])
        sc = self.cfg.scene
        for c in self.colors:
            det = detections.get(c)
            d = self.data
            if cube_found(det):
                assert det is not None
                p = det.cube_xyz - np.array([0.0, 0.0, sc.cube_size / 2])
                d.mocap_pos[self.cube_mocap[c]] = p
                yaw = det.cube_yaw
                d.mocap_quat[self.cube_mocap[c]] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
            else:
                d.mocap_pos[self.cube_mocap[c]] = far
            if cylinder_found(det):
                assert det is not None
                d.mocap_pos[self.cyl_mocap[c]] = det.cylinder_xyz - np.array(
                    [0, 0, sc.cylinder_height / 2]
                )
            else:
                d.mocap_pos[self.cyl_mocap[c]] = far
        self.set_mode(holding=False, ignore=())

    def set_mode(self, holding: bool, ignore: tuple[int, ...], support_ok: bool = False) -> None:
        """Held cube on/off; proxies (geom ids) in ``ignore`` do not count as obstacles.

        ``support_ok``: contact with the table (the support surface) is allowed, as in
        MoveIt's pick approach; the grasp height is trusted to the detection.
        """
        m = self.model
        m.geom_contype[self.table_geom] = 0 if support_ok else self._table_bits[0]
        m.geom_conaffinity[self.table_geom] = 0 if support_ok else self._table_bits[1]
        for g in list(self.cube_geom.values()) + list(self.cyl_geom.values()):
            m.geom_contype[g] = PROXY_CONTYPE
            m.geom_conaffinity[g] = 0 if g in ignore else PROXY_CONAFFINITY
        m.geom_contype[self.held_geom] = ROBOT_CONTYPE if holding else 0
        m.geom_conaffinity[self.held_geom] = ROBOT_CONAFFINITY if holding else 0
        self.finger = self.cfg.scene.cube_size / 2 if holding else self.cfg.executor.gripper_open

    def valid(self, q7: np.ndarray) -> bool:
        """No robot (or held-cube) contact with the table or an obstacle proxy at ``q7``."""
        self.n_checks += 1
        d = self.data
        d.qpos[self.arm_qadr] = q7
        d.qpos[self.finger_qadr] = self.finger
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_collision(self.model, d)
        return d.ncon == 0

    def _valid_state(self, s: ob.State) -> bool:
        return self.valid(np.array([s[i] for i in range(7)]))

    # ---------------------------------------------------------------- IK
    def ik(self, pos: np.ndarray, rot: np.ndarray, q0: np.ndarray) -> np.ndarray | None:
        """Arm joints (7,) putting the TCP at (pos, rot), started from ``q0``; None if unsolved."""
        p = self.pcfg
        cfg = self.ik_cfg
        cfg.update(self._full_q(q0, self.cfg.executor.gripper_open))
        self.posture.set_target(self._full_q(q0, self.cfg.executor.gripper_open))
        self.frame_task.set_target(
            mink.SE3.from_rotation_and_translation(
                mink.SO3.from_matrix(rot), np.asarray(pos, float)
            )
        )
        tasks = [self.frame_task, self.posture]
        for _ in range(p.ik_max_iters):
            v = mink.solve_ik(cfg, tasks, p.ik_dt, "daqp", damping=1e-3, limits=self.limits)
            cfg.integrate_inplace(v, p.ik_dt)
            x = cfg.data.site_xpos[self.tcp]
            R = cfg.data.site_xmat[self.tcp].reshape(3, 3)
            perr = np.linalg.norm(x - pos)
            cos = np.clip((np.trace(rot.T @ R) - 1) / 2, -1.0, 1.0)
            if perr < p.ik_pos_tol and np.arccos(cos) < p.ik_ori_tol:
                q = cfg.q[self.arm_qadr].copy()
                if np.all(q >= self.lo) and np.all(q <= self.hi):
                    return q
                return None
        return None

    def _solve_look_pose(self) -> np.ndarray:
        """Joints with the wrist camera straight down at ``look_height`` over ``look_xy``."""
        cc = self.cfg.camera
        rot = top_down_rotation(LOOK_HAND_YAW)
        d = self.ik_data
        d.qpos[:] = self._full_q(READY_Q, 0.04)
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_camlight(self.model, d)
        cam = self.model.camera(C.WRIST_CAMERA).id
        R_tcp = d.site_xmat[self.tcp].reshape(3, 3)
        # camera offset from TCP in the TCP frame
        off = R_tcp.T @ (d.cam_xpos[cam] - d.site_xpos[self.tcp])
        cam_target = np.array(
            [cc.look_xy[0], cc.look_xy[1], self.cfg.scene.table_height + cc.look_height]
        )
        tcp_target = cam_target - rot @ off
        q0 = READY_Q.copy()
        q0[6] = np.pi / 4 - np.pi / 2  # hand turned from the ready yaw (-pi/2) to LOOK_HAND_YAW
        q = self.ik(tcp_target, rot, q0)
        if q is None:
            raise InvalidParameterError(
                f"No IK solution for the look pose (camera at {cam_target} m looking down); lower "
                "camera.look_height or move camera.look_xy toward the robot."
            )
        return q

    # ---------------------------------------------------------------- OMPL
    def _solve(self, q_start: np.ndarray, q_goal: np.ndarray, seed: int) -> np.ndarray | None:
        """(k, 7) collision-free path from start to goal, or None: no path within
        ``max_validity_checks`` (or an invalid start or goal).

        Raises:
            PlanningTimeoutError: ``solve_time`` (wall clock) ran out first; the outcome
                would depend on the machine's speed, so none is reported.
        """
        p = self.pcfg
        ou.RNG.setSeed(int(seed))
        space = ob.RealVectorStateSpace(7)
        bounds = ob.RealVectorBounds(7)
        for i in range(7):
            bounds.setLow(i, float(self.lo[i]))
            bounds.setHigh(i, float(self.hi[i]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(self._valid_state)
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(p.validity_resolution)
        start, goal = space.allocState(), space.allocState()
        for i in range(7):
            start[i] = float(q_start[i])
            goal[i] = float(q_goal[i])
        ss.setStartAndGoalStates(start, goal)
        planner = self._planner_cls(si)
        if p.range > 0 and hasattr(planner, "setRange"):
            planner.setRange(p.range)
        ss.setPlanner(planner)
        checks0 = self.n_checks
        limit = p.max_validity_checks
        deadline = _clock() + p.solve_time
        stalled = False

        def stop() -> bool:
            # The budget first: a solve past both bounds ends on the deterministic one.
            nonlocal stalled
            if self.n_checks - checks0 > limit:
                return True
            if _clock() > deadline:
                stalled = True
                return True
            return False

        status = ss.solve(ob.PlannerTerminationCondition(stop))
        if not ss.haveExactSolutionPath():
            if stalled:
                raise PlanningTimeoutError(
                    f"an OMPL solve ran past the wall-clock safety net planner.solve_time="
                    f"{p.solve_time:g} s after {self.n_checks - checks0} of its "
                    f"planner.max_validity_checks={limit} checks (the process was stalled or "
                    "starved of CPU), so its sample is not written: rerun the same command to "
                    "resume, or raise planner.solve_time on a machine this slow"
                )
            log.debug("no path within %d checks (%s)", limit, status)
            return None
        if p.simplify:
            ss.simplifySolution()
        path = ss.getSolutionPath()
        return np.array(
            [[path.getState(i)[j] for j in range(7)] for i in range(path.getStateCount())]
        )

    def _straight(self, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
        n = max(2, int(np.ceil(np.max(np.abs(qb - qa)) / self.pcfg.waypoint_step)) + 1)
        return np.linspace(qa, qb, n)

    def _path_valid(self, path: np.ndarray) -> bool:
        dense = resample(path, 0.01)
        return all(self.valid(q) for q in dense)

    # ---------------------------------------------------------------- round
    def plan_round(
        self,
        detections: dict[str, Detection | None],
        target: str,
        rng: np.random.Generator,
        exec_cfg: ExecutorConfig,
    ) -> RoundPlan:
        """Plan the whole pick-and-place round from detections (target cube and cylinder found)."""
        p = self.pcfg
        det = detections[target]
        assert det is not None and cube_found(det) and cylinder_found(det)
        seeds = rng.integers(1, 2**31 - 1, size=2)
        grasp, place = pick_place_points(det, self.cfg)
        poses = {
            "pregrasp": grasp + [0.0, 0.0, p.pregrasp_height],
            "grasp": grasp,
            "lift": grasp + [0.0, 0.0, p.lift_height],
            "preplace": place + [0.0, 0.0, p.preplace_height],
            "place": place,
        }
        tgt_cube, tgt_cyl = self.cube_geom[target], self.cyl_geom[target]
        self.set_world(detections)
        checks0 = self.n_checks
        # Grasp yaw: the cube is symmetric under 90 deg; try the closest-to-neutral finger
        # axis first, then the perpendicular ones, until the straight segments are free.
        yaw0 = grasp_yaw(det.cube_yaw)
        # With approach_ignores_objects and approach_prefers_free_yaw, a yaw whose approach
        # and lift clear the other detected objects is preferred; only when none does is
        # the first one executed trusting the grasp point.
        first: RoundPlan | None = None
        passes = (False, True) if p.approach_ignores_objects and p.approach_prefers_free_yaw \
            else (p.approach_ignores_objects,)
        found: RoundPlan | None = None
        for trust_all in passes:
            first = None
            for yaw in (yaw0, yaw0 + np.pi / 2, yaw0 - np.pi / 2):
                cand = self._straight_segments(poses, yaw, tgt_cube, tgt_cyl, trust_all)
                if cand.ok:
                    found = cand
                    break
                first = first or cand
            if found is not None:
                break
        if found is None:
            assert first is not None
            return first
        plan = found
        q_pre, q_grasp, q_lift, q_preplace, q_place = plan.ik_targets
        approach, lift, descend = (seg.path for seg in plan.segments)
        plan.ok = False
        self.set_mode(holding=False, ignore=())
        p1 = self._solve(self.look_q, q_pre, int(seeds[0]))
        if p1 is None:
            plan.reason = "no_path:look_to_pregrasp"
            return plan
        self.set_mode(holding=True, ignore=(tgt_cube,))
        p2 = self._solve(q_lift, q_preplace, int(seeds[1]))
        if p2 is None:
            plan.reason = "no_path:lift_to_preplace"
            return plan
        s = p.approach_speed_scale
        plan.segments = [
            Segment("to_pregrasp", p1, 0),
            Segment("approach", approach, 0, s),
            Segment("close", q_grasp[None], 1, dwell=exec_cfg.gripper_close_time),
            Segment("lift", lift, 1, s),
            Segment("transport", p2, 1),
            Segment("descend", descend, 1, s),
            Segment("open", q_place[None], 0, dwell=exec_cfg.gripper_open_time),
            Segment("retreat", descend[::-1].copy(), 0, s),
        ]
        plan.solve_stats = {"validity_checks": float(self.n_checks - checks0)}
        plan.ok = True
        return plan

    def _straight_segments(
        self, poses: dict[str, np.ndarray], yaw: float, tgt_cube: int, tgt_cyl: int,
        trust_all: bool,
    ) -> RoundPlan:
        """IK of the five poses at grasp ``yaw`` and the three checked straight segments."""
        rot = top_down_rotation(yaw)
        targets = np.full((len(IK_NAMES), 7), np.nan)
        plan = RoundPlan(ok=False, reason="", ik_targets=targets, grasp_yaw=yaw)
        q_prev = self.look_q
        for i, name in enumerate(IK_NAMES):
            q = self.ik(poses[name], rot, q_prev)
            if q is None:
                plan.reason = f"ik_failed:{name}"
                return plan
            targets[i] = q
            q_prev = q
        q_pre, q_grasp, q_lift, q_preplace, q_place = targets
        trusted: tuple[int, ...] = (tgt_cube,)
        if trust_all:
            trusted = tuple(self.cube_geom.values()) + tuple(self.cyl_geom.values())
        self.set_mode(holding=False, ignore=trusted, support_ok=True)
        approach = self._straight(q_pre, q_grasp)
        if not self._path_valid(approach):
            plan.reason = "collision_in_straight:approach"
            return plan
        self.set_mode(holding=True, ignore=trusted, support_ok=True)
        lift = self._straight(q_grasp, q_lift)
        if not self._path_valid(lift[1:]):
            plan.reason = "collision_in_straight:lift"
            return plan
        self.set_mode(holding=True, ignore=(tgt_cube, tgt_cyl))
        descend = self._straight(q_preplace, q_place)
        if not self._path_valid(descend):
            plan.reason = "collision_in_straight:place"
            return plan
        plan.segments = [
            Segment("approach", approach, 0),
            Segment("lift", lift, 1),
            Segment("descend", descend, 1),
        ]
        plan.ok = True
        return plan


def resample(path: np.ndarray, step: float) -> np.ndarray:
    """Insert points so consecutive rows differ by at most ``step`` (max-norm) [rad]."""
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        for k in range(1, n + 1):
            out.append(a + (b - a) * (k / n))
    return np.array(out)


def _trapezoid_times(s: np.ndarray, v: float, a: float) -> np.ndarray:
    """Times [s] at arc lengths ``s`` (from 0) of a rest-to-rest trapezoidal profile."""
    L = float(s[-1])
    if L <= 0:
        return np.zeros_like(s)
    if L < v * v / a:  # triangular
        v = np.sqrt(L * a)
    ta = v / a
    sa = 0.5 * a * ta * ta
    T = 2 * ta + (L - 2 * sa) / v
    t = np.where(
        s < sa,
        np.sqrt(2 * s / a),
        np.where(s <= L - sa, ta + (s - sa) / v, T - np.sqrt(np.maximum(2 * (L - s) / a, 0.0))),
    )
    return t


def time_parameterize(
    segments: list[Segment], cfg: PlannerConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Whole-round waypoints (n, 7) [rad], times (n,) [s] from motion start, gripper (n,).

    Each segment starts and ends at rest (trapezoidal speed along its max-norm arc length,
    ``max_joint_speed`` and ``max_joint_accel`` scaled by the segment's speed factor); a
    gripper segment holds its pose for its dwell time with the new gripper command.
    """
    q, t, g, _ = time_parameterize_segments(segments, cfg)
    return q, t, g


def time_parameterize_segments(
    segments: list[Segment], cfg: PlannerConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`time_parameterize` and the time each segment ends (len(segments),) [s]."""
    qs: list[np.ndarray] = []
    ts: list[float] = []
    gs: list[int] = []
    ends: list[float] = []
    t0 = 0.0
    for seg in segments:
        if len(seg.path) == 1:
            q = seg.path[0]
            qs += [q, q]
            ts += [t0, t0 + seg.dwell]
            gs += [seg.gripper, seg.gripper]
            t0 += seg.dwell
            ends.append(t0)
            continue
        path = resample(seg.path, cfg.waypoint_step)
        ds = np.max(np.abs(np.diff(path, axis=0)), axis=1)
        s = np.concatenate([[0.0], np.cumsum(ds)])
        t = _trapezoid_times(
            s, cfg.max_joint_speed * seg.speed_scale, cfg.max_joint_accel * seg.speed_scale
        )
        start = 1 if qs else 0
        qs += list(path[start:])
        ts += list(t0 + t[start:])
        gs += [seg.gripper] * (len(path) - start)
        t0 += float(t[-1])
        ends.append(t0)
    return np.array(qs), np.array(ts), np.array(gs, dtype=np.int8), np.array(ends)
