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
the paper counts them: ``max_failed_recoveries`` successive failed recoveries, a rotor tip
closer than ``tip_clearance`` to a trunk ("too_close"), a crash (a MuJoCo contact on the
vehicle), or no progress for ``stall_s`` ("stuck"); each is logged with its cause
(``intervention_log``); after one the vehicle is put back on a clear spot ahead and flies
on. Planning goes through the :class:`~sim.forest.navigation.Navigator` (depth source,
persistent obstacle map, primitives); the reference slows down when the chosen primitive's
free run (distance to its first likely collision) is below ``planner.brake_from``, to a stop
at ``planner.stop_at`` (:mod:`~sim.forest.reference`).

Branching: :meth:`ForestFlight.snapshot` saves the physics with ``mj_getState`` (
``mjSTATE_INTEGRATION``) and the Python-side state (reference, perception buffer, RNG state,
fault state); :meth:`ForestFlight.restore` puts both back, so a failure replays bit-exactly
with each maneuver (:meth:`ForestFlight.counterfactual`).

This module is the loop; each concept it drives has its own module, re-exported here:
:mod:`~sim.forest.reference` (the reference path), :mod:`~sim.forest.imaging` (render,
illumination, fault), :mod:`~sim.forest.observation` (one perceived frame),
:mod:`~sim.forest.probe` (the two-view recovery probe), :mod:`~sim.forest.safety` (crash,
trunk clearance, where to resume), :mod:`~sim.forest.snapshot` (branching),
:mod:`~sim.forest.recovery` (flying and judging maneuvers) and :mod:`~sim.forest.record`
(per-frame records and totals; ``frames.csv`` is written by :func:`datagen.forest.fly`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable

import numpy as np

from sim._mujoco import mujoco
from sim.errors import InvalidParameterError
from sim.forest import constants as C
from sim.forest import failure as F
from sim.forest import probe as P
from sim.forest import recovery as R
from sim.forest import safety as S
from sim.forest import snapshot as B
from sim.forest.camera import ForestCamera
from sim.forest.config import SimConfig
from sim.forest.forest import Forest, build_forest, sun_direction
from sim.forest.imaging import ImagePipeline
from sim.forest.navigation import Navigator, TrajectoryLabel
from sim.forest.observation import Observation, observe, render_needs
from sim.forest.perception import DepthFromMotion
from sim.forest.planner import PrimitivePlanner
from sim.forest.quadrotor import Quadrotor, Reference, yaw_of
from sim.forest.record import FlightStats, FrameRecord, Mode
from sim.forest.recovery import ManeuverResult
from sim.forest.reference import ReferencePath
from sim.forest.snapshot import STATE_SPEC, Snapshot
from sim.forest.transform import FrameTransform

__all__ = [
    "STATE_SPEC",
    "FlightStats",
    "ForestFlight",
    "FrameRecord",
    "ManeuverResult",
    "Observation",
    "Policy",
    "Snapshot",
    "check_policy",
    "fixed_policy",
    "random_policy",
]

log = logging.getLogger(__name__)

Policy = Callable[["ForestFlight", Observation], str]


def check_policy(cfg: SimConfig, policy: Policy | None) -> None:
    """Raise when ``policy`` cannot fly under ``cfg``: maneuvers trigger on the depth-quality
    label, so a recovery policy needs ``failure.depth_label`` on."""
    if policy is not None and not cfg.failure.depth_label:
        raise InvalidParameterError(
            "maneuvers trigger on the depth-quality label, which failure.depth_label="
            "false (or --no-labels) switches off: fly with policy none, or set "
            "failure.depth_label=true"
        )


def flight_streams(seed: int) -> tuple[np.random.Generator, np.random.Generator,
                                       np.random.Generator]:
    """A flight's random streams of ``seed``: (forest, images and perception, policy)."""
    forest_rng, image_rng, policy_rng = np.random.default_rng(seed).spawn(3)
    return forest_rng, image_rng, policy_rng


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
        forest_rng, self.rng, self.policy_rng = flight_streams(seed)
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
        self.images = ImagePipeline(
            self.camera, cfg.illumination, self.to_sun, self.far, self.rng, frame_transform,
            dark_stands=self.forest.stands if fcfg.stands == "dark" else None,
            stand_scale=fcfg.stand_irradiance,
        )
        self.state_size = mujoco.mj_stateSize(self.model, STATE_SPEC)
        self.frame = 0
        self.stats = FlightStats(depth_labelled=cfg.failure.depth_label)
        self.log: list[FrameRecord] = []
        self.on_frame: Callable[[Observation, FrameRecord], None] | None = None
        # whether ``on_frame`` reads an observation's true depth (a video's overlay does); a
        # consumer of the image and label alone (the failure collector) sets it False, and
        # a maneuver's probes then render no depth of the current view where glare does not
        # need it (:func:`~sim.forest.probe.probe`)
        self.on_frame_depth = True
        self.reference = ReferencePath(np.zeros(3), 0.0)
        half = fcfg.width / 2.0 + cfg.map.beyond_edge  # beyond it: occupied (the fence)
        # (x range, y range) [m] of the obstacle maps: the whole forest and a margin
        self.map_extent = ((-5.0, fcfg.length + 10.0), (-half, half))
        # |y| up to which a frame's distance counts as flown in the forest [m]
        self.inside_y = fcfg.width / 2.0 - cfg.flight.edge_margin
        self.nav = Navigator(cfg, self.camera.K, (cfg.camera.height, cfg.camera.width),
                             *self.map_extent, truth_map=cfg.failure.trajectory_label)
        self.tip_radius = S.rotor_tip_radius(self.model)
        self.safety_distance = self.tip_radius + cfg.flight.tip_clearance  # body centre [m]
        self.last_traj: TrajectoryLabel | None = None
        self.intervention_log: list[dict[str, float | str | int]] = []
        self.place(np.array([0.0, 0.0, cfg.flight.altitude]), 0.0)

    # -- placement and reference ---------------------------------------------------------
    def place(self, pos: np.ndarray, yaw: float) -> None:
        """Hover at ``pos``/``yaw`` with a fresh perception buffer and reference."""
        self.quad.place(self.data, pos, yaw)
        self.reference.reset(pos, yaw)
        self.fail_streak = 0
        self.failed_in_row = 0
        self.since_resume = 0
        self.perception.reset()
        self.nav.reset_perception()
        self.best_x = float(pos[0])  # progress since the last placement, for "stuck"
        self.best_x_frame = self.frame if hasattr(self, "frame") else 0

    # The reference path's state, as attributes of the flight (callers set them on resume).
    @property
    def ref_pos(self) -> np.ndarray:
        return self.reference.pos

    @ref_pos.setter
    def ref_pos(self, pos: np.ndarray) -> None:
        self.reference.pos = pos

    @property
    def ref_heading(self) -> float:
        return self.reference.heading

    @ref_heading.setter
    def ref_heading(self, heading: float) -> None:
        self.reference.heading = heading

    @property
    def ref_speed(self) -> float:
        return self.reference.speed

    @ref_speed.setter
    def ref_speed(self, speed: float) -> None:
        self.reference.speed = speed

    @property
    def kappa(self) -> float:
        return self.reference.kappa

    @kappa.setter
    def kappa(self, kappa: float) -> None:
        self.reference.kappa = kappa

    def pos(self) -> np.ndarray:
        return self.data.qpos[self.quad.qadr : self.quad.qadr + 3].copy()

    def yaw(self) -> float:
        return yaw_of(self.quad.state(self.data)[2])

    def _fly_reference(self) -> Reference:
        return self.reference.advance(self.cfg.flight, self.dt, self.data.time)

    # -- perception ------------------------------------------------------------------------
    def observe(self) -> Observation:
        """Render, post-process, estimate depth and label failure at the current state."""
        return observe(self.model, self.data, self.quad, self.images, self.perception,
                       self.rng, self.cfg.failure, self.nav, self.render_needs())

    def render_needs(self) -> tuple[bool, bool]:
        """(colour, depth) this flight's frames render (:func:`~sim.forest.observation.
        render_needs`; a video, ``on_frame``, needs both)."""
        return render_needs(self.cfg, self.nav, video=self.on_frame is not None)

    def probe(self, depth: bool = True) -> tuple[F.FailureLabel, Observation]:
        """Judge perception here: current view vs. one ``probe_baseline`` ahead (see module);
        ``depth`` False: the observation's true depth is not read (not rendered unless glare
        needs it; the label and image are the same)."""
        return P.probe(self.model, self.data, self.probe_data, self.quad, self.images,
                       self.perception, self.rng, self.cfg.failure,
                       self.cfg.maneuver.probe_baseline, self.cfg.flight.speed, depth)

    # -- safety ----------------------------------------------------------------------------
    def crashed(self) -> bool:
        return S.crashed(self.model, self.data, self.quad.body_id)

    def trunk_clearance(self) -> float:
        """Horizontal distance from the body centre to the nearest trunk surface [m]."""
        return S.trunk_clearance(self.forest.trunks, self.pos())

    def too_close(self) -> bool:
        """A rotor tip closer than ``flight.tip_clearance`` to a trunk surface."""
        return self.trunk_clearance() < self.safety_distance

    def stuck(self) -> bool:
        """No progress along the route (1 m) for ``flight.stall_s``."""
        x = float(self.pos()[0])
        if x > self.best_x + 1.0:
            self.best_x, self.best_x_frame = x, self.frame
        return (self.frame - self.best_x_frame) * self.frame_dt > self.cfg.flight.stall_s

    def clear_spot(self, x: float, y_near: float, clearance: float = 1.0) -> np.ndarray:
        """A point at x (or a little farther) with ``clearance`` from every trunk, near y."""
        return S.clear_spot(self.forest.trunks, self.cfg.forest.width / 2.0 - 2.0,
                            self.cfg.flight.altitude, x, y_near, clearance)

    # -- branching -------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        return B.snapshot(self)

    def restore(self, snap: Snapshot) -> None:
        B.restore(self, snap)

    # -- maneuvers -------------------------------------------------------------------------
    def run_maneuver(
        self, name: str, stop_on_recovery: bool = False, record: bool = False
    ) -> ManeuverResult:
        """Fly maneuver ``name`` from the current state; judge recovery by probes during it."""
        return R.run_maneuver(self, name, stop_on_recovery=stop_on_recovery, record=record)

    def counterfactual(
        self, snap: Snapshot, names: tuple[str, ...] = C.MANEUVERS, stop_on_recovery: bool = True
    ) -> dict[str, ManeuverResult]:
        """Replay every maneuver from ``snap``; the state is restored to ``snap`` afterwards."""
        return R.counterfactual(self, snap, names, stop_on_recovery=stop_on_recovery)

    # -- flight ----------------------------------------------------------------------------
    def log_frame(
        self,
        obs: Observation,
        *,
        mode: Mode = "fly",
        failed: bool | None = None,
        primitive: int = -1,
        p_collision: float | None = None,
        maneuver: str = "",
        event: str = "",
        traj: TrajectoryLabel | None = None,
    ) -> None:
        """Append this frame's :class:`FrameRecord` to ``log`` and pass it to ``on_frame``
        (``failed``: the flag acted on; None: the frame's own label)."""
        p = self.pos()
        rec = FrameRecord(
            frame=self.frame,
            t=float(self.data.time),
            x=float(p[0]),
            y=float(p[1]),
            z=float(p[2]),
            yaw=self.yaw(),
            label=obs.label,
            render_ms=obs.render_ms,
            perception_ms=obs.perception_ms,
            mode=mode,
            failed=bool(obs.label.failed) if failed is None else failed,
            primitive=primitive,
            p_collision=p_collision,
            maneuver=maneuver,
            event=event,
            traj=traj,
            quality=obs.quality,
        )
        self.log.append(rec)
        if self.on_frame is not None:
            self.on_frame(obs, rec)

    def plan_heading(self) -> float:
        """The goal heading the next plan is made for [rad], from the reference position,
        which is re-anchored on the vehicle first when it was knocked more than 1 m off
        (:meth:`fly_frame` plans from ``ref_pos``, ``ref_heading`` and this; calling it
        again before the plan changes nothing)."""
        p = self.pos()
        if np.linalg.norm(self.ref_pos[:2] - p[:2]) > 1.0:  # knocked off: re-anchor
            self.ref_pos = p.copy()
        ahead = self.cfg.flight.goal_lookahead
        # a point ``ahead`` on the centre line (0: the route's end + 50 m, the first goal)
        goal = (np.array([self.ref_pos[0] + ahead, 0.0]) if ahead > 0
                else np.array([self.route + 50.0, 0.0]))
        return math.atan2(goal[1] - self.ref_pos[1], goal[0] - self.ref_pos[0])

    def fly_frame(self, obs: Observation) -> tuple[int, float]:
        """Plan with this frame's observation and track the chosen primitive for one frame."""
        fl = self.cfg.flight
        pc = self.cfg.planner
        p = self.pos()
        goal_heading = self.plan_heading()
        t0, c0 = time.perf_counter(), time.process_time()
        plan, self.last_traj = self.nav.plan(self.ref_pos, self.ref_heading, goal_heading,
                                             obs.pose)
        t1, c1 = time.perf_counter(), time.process_time()
        self.stats.plan_ms += (t1 - t0) * 1e3
        self.stats.plan_cpu_ms += (c1 - c0) * 1e3
        self.kappa = plan.curvature
        # brake on time to collision: full speed with brake_from of free run, a stop (still
        # turning at the arc's rate) at stop_at
        run = float(plan.free_run[plan.choice]) if plan.free_run is not None else math.inf
        slow = (run - pc.stop_at) / max(pc.brake_from - pc.stop_at, 1e-6)
        slow = min(max(slow, 0.0), 1.0)
        mc = self.cfg.map
        if math.isfinite(self.nav.cone_run):  # into the unobserved cone: as far as known free
            slow = min(slow, max(mc.cone_speed, self.nav.cone_run / mc.cone_range))
        self.reference.target = fl.speed * slow
        for _ in range(self.steps_per_frame):
            self.quad.step(self.data, self._fly_reference())
        self.stats.physics_ms += (time.perf_counter() - t1) * 1e3
        self.stats.physics_cpu_ms += (time.process_time() - c1) * 1e3
        q = self.pos()
        step = float(np.linalg.norm(q[:2] - p[:2]))
        if abs(float(q[1])) <= self.inside_y:
            self.stats.distance += step
        else:
            self.stats.outside_distance += step
        self.frame += 1
        return plan.choice, float(plan.p_collision[plan.choice])

    def intervene(self, why: str) -> None:
        self.stats.interventions += 1
        if why == "crash":
            self.stats.crashes += 1
        elif why == "too_close":
            self.stats.too_close += 1
        elif why == "stuck":
            self.stats.stuck += 1
        else:
            self.stats.failed_recoveries += 1
        p = self.pos()
        self.intervention_log.append(dict(
            frame=self.frame, x=round(float(p[0]), 3), y=round(float(p[1]), 3), cause=why,
            distance=round(self.stats.distance, 3),
            tip_clearance=round(self.trunk_clearance() - self.tip_radius, 3),
        ))
        log.debug("intervention (%s) at x=%.1f", why, p[0])
        self.place(self.clear_spot(p[0] + 1.0, p[1]), 0.0)

    def step(self, policy: Policy | None, record: bool = True) -> Observation:
        """One frame of flight (a maneuver, when triggered, runs to its end inside)."""
        fl = self.cfg.flight
        check_policy(self.cfg, policy)
        t0, c0 = time.perf_counter(), time.process_time()
        obs = self.observe()
        self.stats.observe_ms += (time.perf_counter() - t0) * 1e3
        self.stats.observe_cpu_ms += (time.process_time() - c0) * 1e3
        failed = self.monitor(obs.label)
        self.stats.frames += 1
        self.stats.flight_frames += 1
        self.stats.failed_frames += int(failed)
        self.stats.render_ms += obs.render_ms
        self.stats.perception_ms += obs.perception_ms
        self.stats.render_cpu_ms += obs.render_cpu_ms
        self.stats.perception_cpu_ms += obs.perception_cpu_ms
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
                self.log_frame(obs, failed=failed, event="failure")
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
        tl = self.last_traj
        if tl is not None:
            self.stats.traj_frames += 1
            self.stats.traj_failed_frames += int(tl.failed)
        if self.crashed():
            event = "crash"
        elif self.too_close():
            event = "too_close"
        elif self.stuck():
            event = "stuck"
        if record:
            self.log_frame(obs, failed=failed, primitive=prim, p_collision=pc, event=event,
                           traj=tl)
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
