"""Scripted execution of a round plan in MuJoCo physics (position-controlled joints, gripper).

Arm actuators are position servos (``kp``, ``kv`` in assets/panda/panda.xml). The servo's
velocity term damps absolute joint velocity, so tracking a moving reference lags by
``v * kv / kp``; the executor feeds the reference velocity forward by commanding
``q_ref + (kv / kp) * dq_ref``. Targets are updated every ``control_dt``; contacts and the
target cube's height are monitored at the same period.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim._mujoco import mujoco
from sim.panda import constants as C
from sim.panda.config import PandaConfig


@dataclass
class ExecutionLog:
    """What the monitor saw during execution (ground truth)."""

    contact_pairs: set[str] = field(default_factory=set)  # "robotGeom|otherGeom" above threshold
    max_contact_force: float = 0.0  # [N] largest unexpected normal force
    cube_start_z: float = 0.0  # [m] target cube center z before motion
    max_cube_rise_closed: float = 0.0  # [m] max rise of the cube while the gripper was closed
    # [deg] largest rotation of the cube relative to the hand while the gripper was closed and
    # the cube lifted (>= labels.lift_min), from the hand-relative orientation at lift-off
    max_hand_rotation_deg: float = 0.0
    hand_R0: np.ndarray | None = None  # (3, 3) cube orientation in the hand frame at lift-off
    sim_time: float = 0.0  # [s]
    steps: int = 0


@dataclass
class ExecutionRun:
    """An execution in progress (:meth:`Executor.begin`, then :meth:`Executor.advance`)."""

    log: ExecutionLog
    ref: np.ndarray  # (n_ticks, 7) servo targets [rad]
    grip: np.ndarray  # (n_ticks,) finger targets [m]
    n_sub: int  # physics steps per control tick
    dt: float  # control tick [s]
    cube_body: int
    cube_geom: int
    tick: int = 0  # ticks run so far

    @property
    def n_ticks(self) -> int:
        return len(self.ref)

    @property
    def done(self) -> bool:
        return self.tick >= self.n_ticks


class Executor:
    """Runs waypoints in a scene model's physics; build once per scene model."""

    def __init__(self, model: mujoco.MjModel, cfg: PandaConfig) -> None:
        self.model = model
        self.cfg = cfg
        self.arm_act = np.array([int(model.actuator(a).id) for a in C.ARM_ACTUATORS])
        self.finger_act = np.array([int(model.actuator(a).id) for a in C.FINGER_ACTUATORS])
        self.hand_body = int(model.body(C.HAND_BODY).id)
        f = float(cfg.executor.grip_force)
        model.actuator_forcerange[self.finger_act] = [-f, f]
        model.opt.noslip_iterations = int(cfg.executor.noslip_iterations)
        gain = model.actuator_gainprm[self.arm_act, 0]
        self.ff = -model.actuator_biasprm[self.arm_act, 2] / gain  # kv / kp [s]
        robot_bodies = set()
        for b in range(model.nbody):
            root = b
            while root != 0 and model.body(root).name != C.ROBOT_ROOT_BODY:
                root = int(model.body_parentid[root])
            if root != 0:
                robot_bodies.add(b)
        self.robot_geom = np.array(
            [int(model.geom_bodyid[g]) in robot_bodies for g in range(model.ngeom)]
        )
        self._force = np.zeros(6)

    def hold(self, data: mujoco.MjData, q7: np.ndarray, gripper: float) -> None:
        data.ctrl[self.arm_act] = q7
        data.ctrl[self.finger_act] = gripper

    def reference(
        self, waypoints: np.ndarray, times: np.ndarray, gripper: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-tick servo targets (n, 7) [rad] (velocity fed forward) and finger targets (n,) [m].

        Linear interpolation of the waypoints in time, then ``final_settle_time`` holding
        the last one.
        """
        ec = self.cfg.executor
        t_end = float(times[-1]) + ec.final_settle_time
        ts = np.arange(int(np.ceil(t_end / dt))) * dt
        grip_val = np.where(gripper > 0, ec.gripper_closed, ec.gripper_open)
        if len(times) < 2:
            return np.repeat(waypoints[-1:], len(ts), axis=0), np.full(len(ts), grip_val[-1])
        dtw = np.diff(times)
        idx = np.clip(np.searchsorted(times, ts, side="right") - 1, 0, len(times) - 2)
        moving = dtw[idx] > 1e-9
        span = np.where(moving, dtw[idx], 1.0)
        a = np.where(moving, np.clip((ts - times[idx]) / span, 0.0, 1.0), 0.0)
        step = waypoints[idx + 1] - waypoints[idx]
        q = waypoints[idx] + a[:, None] * step
        v = np.where(moving[:, None], step / span[:, None], 0.0)
        g = grip_val[idx].astype(float)
        done = ts >= times[-1]
        q[done], v[done], g[done] = waypoints[-1], 0.0, grip_val[-1]
        return q + self.ff * v, g

    def begin(
        self,
        data: mujoco.MjData,
        waypoints: np.ndarray,
        times: np.ndarray,
        gripper: np.ndarray,
        target: str,
    ) -> ExecutionRun:
        """Start following (times, waypoints): the per-tick targets, nothing stepped yet."""
        m, ec = self.model, self.cfg.executor
        n_sub = max(1, int(round(ec.control_dt / m.opt.timestep)))
        dt = n_sub * m.opt.timestep
        cube_body = int(m.body(C.cube_body(target)).id)
        cube_geom = int(m.geom(C.cube_geom(target)).id)
        log = ExecutionLog(cube_start_z=float(data.xpos[cube_body, 2]))
        ref, grip = self.reference(waypoints, times, gripper, dt)
        return ExecutionRun(log, ref, grip, n_sub, dt, cube_body, cube_geom)

    def advance(self, data: mujoco.MjData, run: ExecutionRun, n_ticks: int) -> None:
        """Run up to ``n_ticks`` more control ticks of ``run`` (stops at its end)."""
        m, ec, lc = self.model, self.cfg.executor, self.cfg.labels
        log, ref, grip, n_sub = run.log, run.ref, run.grip, run.n_sub
        cube_body, cube_geom = run.cube_body, run.cube_geom
        force = self._force
        end = min(run.n_ticks, run.tick + max(0, int(n_ticks)))
        for k in range(run.tick, end):
            g = grip[k]
            data.ctrl[self.arm_act] = ref[k]
            data.ctrl[self.finger_act] = g
            mujoco.mj_step(m, data, nstep=n_sub)
            if g == ec.gripper_closed:
                rise = float(data.xpos[cube_body, 2]) - log.cube_start_z
                log.max_cube_rise_closed = max(log.max_cube_rise_closed, rise)
                if rise >= lc.lift_min:
                    self._hand_rotation(data, log, cube_body)
            if data.ncon:
                geoms = data.contact.geom[: data.ncon]
                rob = self.robot_geom[geoms]
                hits = np.nonzero((rob[:, 0] != rob[:, 1]) & np.all(geoms != cube_geom, axis=1))[0]
                for c in hits:
                    mujoco.mj_contactForce(m, data, int(c), force)
                    fn = abs(float(force[0]))
                    if fn < lc.collision_force_min:
                        continue
                    g1, g2 = int(geoms[c, 0]), int(geoms[c, 1])
                    rg, og = (g1, g2) if rob[c, 0] else (g2, g1)
                    log.contact_pairs.add(f"{m.geom(rg).name}|{m.geom(og).name}")
                    log.max_contact_force = max(log.max_contact_force, fn)
        run.tick = end
        log.sim_time = run.tick * run.dt
        log.steps = run.tick * n_sub

    def _hand_rotation(self, data: mujoco.MjData, log: ExecutionLog, cube_body: int) -> None:
        """Track the cube's rotation in the hand (slip, turning about the grasp axis)."""
        rel = data.xmat[self.hand_body].reshape(3, 3).T @ data.xmat[cube_body].reshape(3, 3)
        if log.hand_R0 is None:
            log.hand_R0 = rel.copy()
            return
        c = (float(np.trace(log.hand_R0.T @ rel)) - 1.0) / 2.0
        ang = float(np.degrees(np.arccos(min(1.0, max(-1.0, c)))))
        log.max_hand_rotation_deg = max(log.max_hand_rotation_deg, ang)

    def execute(
        self,
        data: mujoco.MjData,
        waypoints: np.ndarray,
        times: np.ndarray,
        gripper: np.ndarray,
        target: str,
    ) -> ExecutionLog:
        """Follow (times, waypoints) with the gripper commands, then settle; monitor contacts."""
        run = self.begin(data, waypoints, times, gripper, target)
        self.advance(data, run, run.n_ticks)
        return run.log
