"""Quadrotor control in MuJoCo physics: cascaded position -> thrust vector -> SO(3) attitude.

The outer loop turns position and velocity errors (plus the reference acceleration) into a
desired force vector, limited to ``max_tilt_deg`` from vertical. Its direction and the
reference yaw give the desired attitude R_d; the inner loop is the geometric SO(3) PD of
Lee et al. (2010). Collective thrust and body torque are mixed into the four rotor thrusts
by inverting the actuators' gear (thrust along each rotor axis, +-k yaw reaction torque).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

import sim  # noqa: F401
from sim._mujoco import mujoco
from sim.forest import constants as C
from sim.forest.config import ControllerConfig


class Reference(NamedTuple):
    """A reference state for the controller (world frame)."""

    pos: np.ndarray  # (3,) [m]
    vel: np.ndarray  # (3,) [m/s]
    acc: np.ndarray  # (3,) [m/s^2]
    yaw: float  # [rad]
    yaw_rate: float = 0.0  # [rad/s]
    yaw_acc: float = 0.0  # [rad/s^2]


def hover(pos: np.ndarray, yaw: float) -> Reference:
    z = np.zeros(3)
    return Reference(np.asarray(pos, float).copy(), z, z.copy(), float(yaw))


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=float))
    return m.reshape(3, 3)


def yaw_of(R: np.ndarray) -> float:
    """Heading of the body x axis projected on the ground [rad]."""
    return math.atan2(R[1, 0], R[0, 0])


def _vee(S: np.ndarray) -> np.ndarray:
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def _norm(x: np.ndarray) -> float:
    """|x| of a (3,) vector: np.linalg.norm's own arithmetic, sqrt(x . x) (bit-identical),
    without its argument handling (~10 us a call, twice in every control step)."""
    return math.sqrt(x.dot(x))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two (3,) vectors: np.cross's own arithmetic (bit-identical) without its
    axis handling, which cost ~2.5 ms of every 25 control steps (one camera frame)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


class Quadrotor:
    """Controller and mixer for the quadrotor of ``assets/forest/quadrotor.xml``."""

    def __init__(self, model: mujoco.MjModel, cfg: ControllerConfig) -> None:
        self.model = model
        self.cfg = cfg
        body = model.body(C.QUAD_BODY)
        self.body_id = body.id
        self.mass = float(model.body_subtreemass[body.id])
        self.inertia = model.body_inertia[body.id].copy()  # (3,) principal [kg m^2]
        jnt = model.joint(C.QUAD_JOINT)
        self.qadr = int(jnt.qposadr[0])
        self.vadr = int(jnt.dofadr[0])
        self.act_ids = np.array([model.actuator(n).id for n in C.MOTORS])
        # Mixer: [T, tx, ty, tz] = A @ u, from each rotor's site position and yaw gear.
        A = np.zeros((4, 4))
        for k, (site, aid) in enumerate(zip(C.ROTOR_SITES, self.act_ids)):
            x, y, _ = model.site(site).pos
            gear = model.actuator_gear[aid]
            A[:, k] = [gear[2], y * gear[2], -x * gear[2], gear[5]]
        self.mix = np.linalg.inv(A)
        self.ctrl_lo = model.actuator_ctrlrange[self.act_ids, 0].copy()
        self.ctrl_hi = model.actuator_ctrlrange[self.act_ids, 1].copy()
        self.kp = np.asarray(cfg.kp)
        self.kd = np.asarray(cfg.kd)
        self.kr = np.asarray(cfg.kr)
        self.kw = np.asarray(cfg.kw)
        self.tan_tilt = math.tan(math.radians(cfg.max_tilt_deg))

    def state(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position (3,), world velocity (3,), rotation (3, 3), body angular velocity (3,)."""
        q = data.qpos[self.qadr : self.qadr + 7]
        v = data.qvel[self.vadr : self.vadr + 6]
        return q[:3].copy(), v[:3].copy(), quat_to_mat(q[3:7]), v[3:6].copy()

    def control(self, data: mujoco.MjData, ref: Reference) -> np.ndarray:
        """Rotor thrusts (4,) [N] tracking ``ref``."""
        p, v, R, w = self.state(data)
        g = C.GRAVITY
        a = ref.acc - self.kp * (p - ref.pos) - self.kd * (v - ref.vel)
        a[2] += g
        a[2] = max(a[2], 0.2 * g)
        horiz = math.hypot(a[0], a[1])
        lim = a[2] * self.tan_tilt
        if horiz > lim:
            a[:2] *= lim / horiz
        F = self.mass * a
        b3 = F / _norm(F)
        b1c = np.array([math.cos(ref.yaw), math.sin(ref.yaw), 0.0])
        b2 = _cross(b3, b1c)
        b2 /= _norm(b2)
        Rd = np.empty((3, 3))  # columns b1, b2, b3 (np.column_stack's values, C order)
        Rd[:, 0], Rd[:, 1], Rd[:, 2] = _cross(b2, b3), b2, b3
        thrust = float(F @ R[:, 2])
        eR = 0.5 * _vee(Rd.T @ R - R.T @ Rd)
        wd = R.T @ np.array([0.0, 0.0, ref.yaw_rate])
        ew = w - wd
        J = self.inertia
        tau = -self.kr * eR - self.kw * ew + _cross(w, J * w)
        tau[2] += J[2] * ref.yaw_acc
        u = self.mix @ np.array([thrust, *tau])
        # np.clip's values (min(max(u, lo), hi)) without its wrapper's overhead
        return np.minimum(np.maximum(u, self.ctrl_lo), self.ctrl_hi)

    def step(self, data: mujoco.MjData, ref: Reference, n: int = 1) -> None:
        """Apply control and advance physics ``n`` steps (control recomputed each step)."""
        for _ in range(n):
            data.ctrl[self.act_ids] = self.control(data, ref)
            mujoco.mj_step(self.model, data)

    def place(self, data: mujoco.MjData, pos: np.ndarray, yaw: float) -> None:
        """Teleport to a hovering pose (zero velocity) and recompute derived quantities."""
        data.qpos[self.qadr : self.qadr + 3] = pos
        data.qpos[self.qadr + 3 : self.qadr + 7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        data.qvel[self.vadr : self.vadr + 6] = 0.0
        mujoco.mj_forward(self.model, data)
