"""The forest flight loop: camera at 16 fps, depth from motion, failure labels, planning,
recovery maneuvers, interventions, and branching from a saved state.

:class:`ForestFlight` owns one forest, one quadrotor in MuJoCo physics and the camera
pipeline. Each frame it renders RGB and true depth, applies the illumination model and the
scheduled camera fault, estimates depth from motion, labels perception failure against the
true depth, and (in flight) picks one of the 78 primitives and tracks it for one frame.
``trigger_frames`` successive failed frames start a recovery maneuver chosen by a policy;
a maneuver has *recovered* when perception succeeds at any probe during it. A probe judges
the view as the flight would: the current frame against one rendered ``probe_baseline``
ahead (hovering gives no parallax, so the vehicle's own motion cannot). Interventions, as
the paper counts them: ``max_failed_recoveries`` successive failed recoveries, the body
closer than ``safety_distance`` to a trunk, or a crash (a MuJoCo contact on the vehicle);
after one the vehicle is put back on a clear spot ahead and flies on.

Branching: :meth:`ForestFlight.snapshot` saves the physics with ``mj_getState`` (
``mjSTATE_INTEGRATION``) and the Python-side state (reference, perception buffer, RNG state,
fault state); :meth:`ForestFlight.restore` puts both back, so a failure replays bit-exactly
with each maneuver (:meth:`ForestFlight.counterfactual`).
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import cv2
import numpy as np

from sim._mujoco import mujoco
from sim.errors import InvalidParameterError
from sim.forest import constants as C
from sim.forest import failure as F
from sim.forest import maneuvers as M
from sim.forest.camera import CameraPose, ForestCamera
from sim.forest.config import SimConfig
from sim.forest.forest import Forest, build_forest, sun_direction
from sim.forest.illumination import apply_illumination, sun_pixel, sun_visibility
from sim.forest.perception import DepthEstimate, DepthFromMotion
from sim.forest.planner import PrimitivePlanner
from sim.forest.quadrotor import Quadrotor, Reference, yaw_of
from sim.forest.transform import FrameTransform

log = logging.getLogger(__name__)

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


class Observation(NamedTuple):
    image: np.ndarray  # (h, w, 3) uint8, what the camera delivers (illumination, fault)
    depth: np.ndarray  # (h, w) float32 true z-depth [m]
    pose: CameraPose
    estimate: DepthEstimate
    label: F.FailureLabel
    render_ms: float
    perception_ms: float


class ManeuverResult(NamedTuple):
    name: str
    recovered: bool
    recovery_frame: int  # frames into the maneuver of the first successful probe (-1: none)
    frames: int  # frames flown
    crashed: bool
    labels: tuple[F.FailureLabel, ...]  # one per probe


class Snapshot(NamedTuple):
    mj: np.ndarray  # mj_getState(..., mjSTATE_INTEGRATION)
    py: dict[str, Any]


@dataclass
class FlightStats:
    frames: int = 0
    flight_frames: int = 0
    failed_frames: int = 0
    distance: float = 0.0  # flown in flight mode [m]
    maneuvers: int = 0
    recovered: int = 0
    interventions: int = 0
    crashes: int = 0
    too_close: int = 0
    failed_recoveries: int = 0  # interventions from successive failed recoveries
    wall_s: float = 0.0
    render_ms: float = 0.0  # mean
    perception_ms: float = 0.0  # mean

    def as_dict(self) -> dict[str, float]:
        d = dataclasses.asdict(self)
        d["distance_per_intervention"] = self.distance / max(self.interventions, 1)
        d["failure_rate"] = self.failed_frames / max(self.frames, 1)
        d["recovery_rate"] = self.recovered / max(self.maneuvers, 1)
        return d


Policy = Callable[["ForestFlight", Observation], str]


class ForestFlight:
    """One forest, one quadrotor, one camera pipeline (see module docstring)."""

    def __init__(
        self,
        cfg: SimConfig,
        seed: int,
        distance: float = 100.0,
        frame_transform: FrameTransform | None = None,
    ) -> None:
        """``frame_transform``: the camera fault, built by the caller (``sim`` builds no
        faults): ``faults.camera_schedule(cfg.fault.name, cfg.fault.severity, seed,
        cfg.camera.width)``, or ``datagen.forest.make_flight(cfg, seed, distance)``."""
        cfg.validate()
        if cfg.fault.name and frame_transform is None:
            raise InvalidParameterError(
                f"cfg.fault names {cfg.fault.name!r} but no frame_transform was given: pass "
                "faults.camera_schedule(cfg.fault.name, cfg.fault.severity, seed, "
                "cfg.camera.width), or build the flight with datagen.forest.make_flight"
            )
        self.cfg = cfg
        self.seed = seed
        self.route = float(distance)
        root = np.random.default_rng(seed)
        forest_rng, self.rng, self.policy_rng = root.spawn(3)
        fcfg = dataclasses.replace(cfg.forest, length=max(cfg.forest.length, distance + 15.0))
        self.forest: Forest = build_forest(fcfg, forest_rng)
        self.model = self.forest.model
        self.data = mujoco.MjData(self.model)
        self.probe_data = mujoco.MjData(self.model)
        self.quad = Quadrotor(self.model, cfg.controller)
        self.camera = ForestCamera(self.forest, cfg.camera)
        self.perception = DepthFromMotion(cfg.perception, self.camera.K)
        self.planner = PrimitivePlanner(cfg.planner)
        self.monitor = F.FailureMonitor(cfg.failure)
        self.frame_transform = frame_transform
        self.dt = float(self.model.opt.timestep)
        self.steps_per_frame = max(1, int(round(1.0 / (cfg.camera.fps * self.dt))))
        self.frame_dt = self.steps_per_frame * self.dt
        self.to_sun = -sun_direction(fcfg.sun_azimuth, fcfg.sun_elevation)
        self.far = float(self.model.vis.map.zfar * self.model.stat.extent)
        self.state_size = mujoco.mj_stateSize(self.model, STATE_SPEC)
        self.frame = 0
        self.memory: list[np.ndarray] = []  # estimated world points of recent frames
        self.stats = FlightStats()
        self.log: list[dict[str, Any]] = []
        self.on_frame: Callable[[Observation, dict[str, Any]], None] | None = None
        self.place(np.array([0.0, 0.0, cfg.flight.altitude]), 0.0)

    # -- placement and reference ---------------------------------------------------------
    def place(self, pos: np.ndarray, yaw: float) -> None:
        """Hover at ``pos``/``yaw`` with a fresh perception buffer and reference."""
        self.quad.place(self.data, pos, yaw)
        self.ref_pos = np.asarray(pos, float).copy()
        self.ref_heading = float(yaw)
        self.ref_speed = 0.0
        self.kappa = 0.0
        self.fail_streak = 0
        self.failed_in_row = 0
        self.since_resume = 0
        self.perception.reset()
        self.memory = []

    def pos(self) -> np.ndarray:
        return self.data.qpos[self.quad.qadr : self.quad.qadr + 3].copy()

    def yaw(self) -> float:
        return yaw_of(self.quad.state(self.data)[2])

    def _fly_reference(self) -> Reference:
        fl = self.cfg.flight
        accel = 1.5  # speed ramp after a hover [m/s^2]
        v_prev = self.ref_speed
        v = min(fl.speed, v_prev + accel * self.dt)
        self.ref_speed = v
        self.ref_heading += self.kappa * v * self.dt
        c, s = math.cos(self.ref_heading), math.sin(self.ref_heading)
        self.ref_pos = self.ref_pos + v * self.dt * np.array([c, s, 0.0])
        self.ref_pos[2] = fl.altitude
        vel = v * np.array([c, s, 0.0])
        acc = v * v * self.kappa * np.array([-s, c, 0.0]) + (v - v_prev) / self.dt * np.array(
            [c, s, 0.0]
        )
        yaw, rate, yacc = self.ref_heading, self.kappa * v, 0.0
        if fl.yaw_weave_deg > 0:
            A = math.radians(fl.yaw_weave_deg)
            w = 2 * math.pi / fl.yaw_weave_period
            t = self.data.time
            yaw += A * math.sin(w * t)
            rate += A * w * math.cos(w * t)
            yacc = -A * w * w * math.sin(w * t)
        return Reference(self.ref_pos.copy(), vel, acc, yaw, rate, yacc)

    # -- perception ------------------------------------------------------------------------
    def _image(
        self,
        rgb: np.ndarray,
        depth: np.ndarray,
        pose: CameraPose,
        gyro: np.ndarray,
        ahead_s: float = 0.0,
    ) -> np.ndarray:
        """The camera's frame: illumination effects, then the scheduled fault at the frame
        time (``ahead_s`` later for a probe view, so that it gets its own noise)."""
        il = self.cfg.illumination
        px = sun_pixel(pose, self.camera.K, self.to_sun)
        vis = sun_visibility(depth, px, self.far, radius=int(0.08 * depth.shape[1]))
        f = self.camera.K[0, 0]
        motion = (f * gyro[2] * il.exposure_s, f * gyro[1] * il.exposure_s)
        img = apply_illumination(rgb, il, self.rng, sun_px=px, sun_visible=vis, motion_px=motion)
        if self.frame_transform is None:
            return img
        return np.asarray(self.frame_transform(img, float(self.data.time) + ahead_s), np.uint8)

    def _render(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, CameraPose, float]:
        t0 = time.perf_counter()
        rgb, depth = self.camera.render(data)
        assert depth is not None
        return rgb, depth, self.camera.pose(data), (time.perf_counter() - t0) * 1e3

    def observe(self) -> Observation:
        """Render, post-process, estimate depth and label failure at the current state."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        rgb, depth, pose, render_ms = self._render(self.data)
        gyro = self.quad.state(self.data)[3]
        img = self._image(rgb, depth, pose, gyro)
        t0 = time.perf_counter()
        gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        est = self.perception.update(gray, pose, self.rng)
        perception_ms = (time.perf_counter() - t0) * 1e3
        lab = F.label(est, depth, self.cfg.failure)
        return Observation(img, depth, pose, est, lab, render_ms, perception_ms)

    def probe(self) -> tuple[F.FailureLabel, Observation]:
        """Judge perception here: current view vs. one ``probe_baseline`` ahead (see module)."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        rgb, depth, pose, render_ms = self._render(self.data)
        gyro = self.quad.state(self.data)[3]
        img = self._image(rgb, depth, pose, gyro)
        pd = self.probe_data
        pd.qpos[:] = self.data.qpos
        yaw = self.yaw()
        b = self.cfg.maneuver.probe_baseline
        pd.qpos[self.quad.qadr : self.quad.qadr + 2] += b * np.array([math.cos(yaw), math.sin(yaw)])
        mujoco.mj_kinematics(self.model, pd)
        mujoco.mj_camlight(self.model, pd)
        rgb2, depth2, pose2, _ = self._render(pd)
        img2 = self._image(rgb2, depth2, pose2, gyro, ahead_s=b / self.cfg.flight.speed)
        t0 = time.perf_counter()
        g1 = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        g2 = cv2.cvtColor(img2, cv2.COLOR_RGB2GRAY)
        est = self.perception.pair(g1, pose, g2, pose2, rng=self.rng)
        perception_ms = (time.perf_counter() - t0) * 1e3
        lab = F.label(est, depth2, self.cfg.failure)
        return lab, Observation(img, depth, pose, est, lab, render_ms, perception_ms)

    def obstacle_points(self, obs: Observation) -> np.ndarray:
        """World points the planner treats as obstacles (estimated, or true in survey mode)."""
        if self.cfg.planner.depth_source == "true":
            z = obs.depth[::4, ::4]
            v, u = np.mgrid[0 : obs.depth.shape[0] : 4, 0 : obs.depth.shape[1] : 4]
            m = z < 20.0
            Kinv = np.linalg.inv(self.camera.K)
            rays = np.stack([u[m], v[m], np.ones(m.sum())], axis=1) @ Kinv.T
            pts = (rays * z[m][:, None]) @ obs.pose.R.T + obs.pose.t
            return pts
        self.memory.append(obs.estimate.points)
        self.memory = self.memory[-self.cfg.planner.memory_frames :]
        return np.concatenate(self.memory, axis=0) if self.memory else np.zeros((0, 3))

    # -- safety ----------------------------------------------------------------------------
    def crashed(self) -> bool:
        d = self.data
        body = self.model.geom_bodyid
        for i in range(d.ncon):
            c = d.contact[i]
            if body[c.geom1] == self.quad.body_id or body[c.geom2] == self.quad.body_id:
                return True
        return False

    def trunk_clearance(self) -> float:
        """Horizontal distance from the body centre to the nearest trunk surface [m]."""
        tr = self.forest.trunks
        if len(tr) == 0:
            return math.inf
        p = self.pos()
        return float(np.min(np.hypot(tr[:, 0] - p[0], tr[:, 1] - p[1]) - tr[:, 2]))

    def clear_spot(self, x: float, y_near: float, clearance: float = 1.0) -> np.ndarray:
        """A point at x (or a little farther) with ``clearance`` from every trunk, near y."""
        tr = self.forest.trunks
        half = self.cfg.forest.width / 2.0 - 2.0
        for dx in np.arange(0.0, 10.0, 0.5):
            ys = np.linspace(-half, half, 81)
            ys = ys[np.argsort(np.abs(ys - y_near))]
            for y in ys:
                d = np.hypot(tr[:, 0] - (x + dx), tr[:, 1] - y) - tr[:, 2]
                if len(tr) == 0 or d.min() > clearance:
                    return np.array([x + dx, y, self.cfg.flight.altitude])
        return np.array([x, 0.0, self.cfg.flight.altitude])

    # -- branching -------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        st = np.empty(self.state_size)
        mujoco.mj_getState(self.model, self.data, st, STATE_SPEC)
        py = dict(
            ref=(self.ref_pos.copy(), self.ref_heading, self.ref_speed, self.kappa),
            counters=(self.fail_streak, self.failed_in_row, self.since_resume, self.frame),
            perception=self.perception.get_state(),
            monitor=self.monitor.get_state(),
            rng=copy.deepcopy(self.rng.bit_generator.state),
            faults=None if self.frame_transform is None else self.frame_transform.get_state(),
            memory=list(self.memory),
        )
        return Snapshot(st, py)

    def restore(self, snap: Snapshot) -> None:
        mujoco.mj_setState(self.model, self.data, snap.mj, STATE_SPEC)
        mujoco.mj_forward(self.model, self.data)
        p = snap.py
        pos, self.ref_heading, self.ref_speed, self.kappa = p["ref"]
        self.ref_pos = pos.copy()
        self.fail_streak, self.failed_in_row, self.since_resume, self.frame = p["counters"]
        self.perception.set_state(p["perception"])
        self.monitor.set_state(p["monitor"])
        self.rng.bit_generator.state = copy.deepcopy(p["rng"])
        if self.frame_transform is not None and p["faults"] is not None:
            self.frame_transform.set_state(p["faults"])
        self.memory = list(p["memory"])

    # -- maneuvers -------------------------------------------------------------------------
    def run_maneuver(
        self, name: str, stop_on_recovery: bool = False, record: bool = False
    ) -> ManeuverResult:
        """Fly maneuver ``name`` from the current state; judge recovery by probes during it."""
        mc = self.cfg.maneuver
        start = self.pos()
        start_yaw = self.yaw()
        n = int(round(M.total_duration(mc) / self.frame_dt))
        first_judged = int(round(mc.hover_before / self.frame_dt))
        labels: list[F.FailureLabel] = []
        recovery = -1
        crashed = False
        for k in range(n):
            if k >= first_judged and (k - first_judged) % mc.probe_every == 0:
                lab, obs = self.probe()
                labels.append(lab)
                if recovery < 0 and not lab.failed:
                    recovery = k
                if record:
                    self._record(obs, mode="maneuver", maneuver=name, failed=lab.failed)
                if stop_on_recovery and recovery >= 0:
                    return ManeuverResult(name, True, recovery, k + 1, crashed, tuple(labels))
            for _ in range(self.steps_per_frame):
                t = (k * self.steps_per_frame + _) * self.dt
                ref = M.reference(name, t, start, start_yaw, mc)  # type: ignore[arg-type]
                self.quad.step(self.data, ref)
            self.frame += 1
            if self.crashed():
                crashed = True
                break
        return ManeuverResult(name, recovery >= 0, recovery, k + 1, crashed, tuple(labels))

    def counterfactual(
        self, snap: Snapshot, names: tuple[str, ...] = C.MANEUVERS, stop_on_recovery: bool = True
    ) -> dict[str, ManeuverResult]:
        """Replay every maneuver from ``snap``; the state is restored to ``snap`` afterwards."""
        out = {}
        for name in names:
            self.restore(snap)
            out[name] = self.run_maneuver(name, stop_on_recovery=stop_on_recovery)
        self.restore(snap)
        return out

    # -- flight ----------------------------------------------------------------------------
    def _record(self, obs: Observation, **extra: Any) -> None:
        p = self.pos()
        row: dict[str, Any] = dict(
            frame=self.frame,
            t=round(float(self.data.time), 4),
            x=round(float(p[0]), 4),
            y=round(float(p[1]), 4),
            z=round(float(p[2]), 4),
            yaw=round(self.yaw(), 4),
            raw_failed=bool(obs.label.failed),
            rel_error=round(obs.label.rel_error, 4) if obs.label.n_points else "",
            coverage=round(obs.label.coverage, 4),
            n_points=obs.label.n_points,
            reason=obs.label.reason,
            render_ms=round(obs.render_ms, 2),
            perception_ms=round(obs.perception_ms, 2),
            mode="fly",
            failed=bool(obs.label.failed),
            primitive=-1,
            p_collision="",
            maneuver="",
            event="",
        )
        row.update(extra)
        self.log.append(row)
        if self.on_frame is not None:
            self.on_frame(obs, row)

    def fly_frame(self, obs: Observation) -> tuple[int, float]:
        """Plan with this frame's observation and track the chosen primitive for one frame."""
        fl = self.cfg.flight
        pts = self.obstacle_points(obs)
        p = self.pos()
        if np.linalg.norm(self.ref_pos[:2] - p[:2]) > 1.0:  # knocked off: re-anchor
            self.ref_pos = p.copy()
        goal = np.array([self.route + 50.0, 0.0])
        goal_heading = math.atan2(goal[1] - self.ref_pos[1], goal[0] - self.ref_pos[0])
        plan = self.planner.plan(pts, self.ref_pos, self.ref_heading, goal_heading, fl.altitude)
        self.kappa = plan.curvature
        for _ in range(self.steps_per_frame):
            self.quad.step(self.data, self._fly_reference())
        self.stats.distance += float(np.linalg.norm(self.pos()[:2] - p[:2]))
        self.frame += 1
        return plan.choice, float(plan.p_collision[plan.choice])

    def intervene(self, why: str) -> None:
        self.stats.interventions += 1
        if why == "crash":
            self.stats.crashes += 1
        elif why == "too_close":
            self.stats.too_close += 1
        else:
            self.stats.failed_recoveries += 1
        p = self.pos()
        log.debug("intervention (%s) at x=%.1f", why, p[0])
        self.place(self.clear_spot(p[0] + 1.0, p[1]), 0.0)

    def step(self, policy: Policy | None, record: bool = True) -> Observation:
        """One frame of flight (a maneuver, when triggered, runs to its end inside)."""
        fl = self.cfg.flight
        obs = self.observe()
        failed = self.monitor(obs.label)
        self.stats.frames += 1
        self.stats.flight_frames += 1
        self.stats.failed_frames += int(failed)
        self.stats.render_ms += obs.render_ms
        self.stats.perception_ms += obs.perception_ms
        self.since_resume += 1
        self.fail_streak = self.fail_streak + 1 if failed else 0
        event = ""
        trigger = (
            policy is not None
            and self.fail_streak >= fl.trigger_frames
            and self.since_resume > fl.warmup_frames
        )
        if trigger:
            assert policy is not None
            if record:
                self._record(obs, failed=failed, event="failure")
            while True:
                name = policy(self, obs)
                res = self.run_maneuver(name, record=record)
                self.stats.maneuvers += 1
                if res.crashed:
                    self.intervene("crash")
                    break
                if res.recovered:
                    self.stats.recovered += 1
                    self.failed_in_row = 0
                    break
                self.failed_in_row += 1
                if self.failed_in_row >= fl.max_failed_recoveries:
                    self.intervene("failed_recoveries")
                    break
            self.fail_streak = 0
            self.since_resume = 0
            self.perception.reset()  # the fused obstacle points stay: they are in the world frame
            self.ref_pos = self.pos()
            self.ref_heading = self.yaw()
            self.ref_speed = 0.0
            return obs
        prim, pc = self.fly_frame(obs)
        if self.crashed():
            event = "crash"
        elif self.trunk_clearance() < fl.safety_distance:
            event = "too_close"
        if record:
            self._record(obs, failed=failed, primitive=prim, p_collision=round(pc, 4), event=event)
        if event:
            self.intervene(event)
        return obs

    def progress(self) -> float:
        return float(self.pos()[0])

    def close(self) -> None:
        self.camera.close()


def random_policy(flight: ForestFlight, obs: Observation) -> str:
    """The paper's baseline: a maneuver drawn uniformly."""
    return str(flight.policy_rng.choice(C.MANEUVERS))


def fixed_policy(name: str) -> Policy:
    def pol(flight: ForestFlight, obs: Observation) -> str:
        return name

    return pol
