"""One round of the color-match game: look, render, detect, plan, execute, label.

Random streams (all derived from the sample ``seed``, nothing global):

* ``np.random.default_rng([seed, 0])``: layout (positions, cube yaws), then target color;
* ``np.random.default_rng([seed, 1])``: passed to ``image_transform(rgb, rng)`` (faults);
* ``np.random.default_rng([seed, 2])``: OMPL seeds (``ou.RNG.setSeed`` before each solve).

The same seed gives byte-identical images and the same label in one process and across
processes, whatever ran before (models are reset every episode).

**Counterfactual guarantee.** Everything downstream of the wrist image depends only on the
detections (and on ``seed``): planning uses detected positions, and the physical layout
depends only on ``seed``. So two runs with the same seed whose detections are equal get the
same plan, the same execution and the same label; a caller may skip the clean
counterfactual run when the faulty detections equal the clean ones (compare with
:func:`detections_equal`).
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from sim._mujoco import mujoco
from sim.errors import InvalidParameterError
from sim.panda import constants as C
from sim.panda.appearance import Appearance, Draw
from sim.panda.camera import Cameras, project
from sim.panda.config import PandaConfig, default_config
from sim.panda.executor import ExecutionRun, Executor
from sim.panda.labels import label, measure
from sim.panda.perception import (
    count_blobs,
    cube_found,
    cylinder_found,
    detect,
    masked_image,
)
from sim.panda.planning import (
    IK_NAMES,
    MotionPlanner,
    pick_place_points,
    time_parameterize_segments,
)
from sim.panda.scene import (
    Layout,
    apply_layout,
    build_robot_model,
    build_scene,
    sample_layout,
    set_grasp_target,
)
from sim.panda.types import Detection, EpisodeResult, Outcome

log = logging.getLogger(__name__)

ImageTransform = Callable[[np.ndarray, np.random.Generator], np.ndarray]
# Hook for controlled experiments (tests): detections -> detections, before planning.
DetectionTransform = Callable[[dict[str, "Detection | None"], str], dict[str, "Detection | None"]]


def detections_equal(a: dict[str, Detection | None], b: dict[str, Detection | None]) -> bool:
    """True when two detection dicts are identical (NaN == NaN), so outcomes are equal."""
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = a[k], b[k]
        if x is None or y is None:
            if x is not y:
                return False
            continue
        for f in ("cube_px", "cube_xyz", "cylinder_px", "cylinder_xyz"):
            if not np.array_equal(getattr(x, f), getattr(y, f), equal_nan=True):
                return False
        if not (x.cube_yaw == y.cube_yaw or (np.isnan(x.cube_yaw) and np.isnan(y.cube_yaw))):
            return False
    return True


def offset_detection(
    det: Detection,
    cube: tuple[float, float, float] = (0.0, 0.0, 0.0),
    cylinder: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Detection:
    """A copy of ``det`` with the cube / cylinder positions shifted by the given [m]."""
    return replace(
        det,
        cube_xyz=det.cube_xyz + np.asarray(cube),
        cylinder_xyz=det.cylinder_xyz + np.asarray(cylinder),
    )


def true_poses(lay: Layout) -> dict[str, dict[str, list[float]]]:
    """The layout as the dataset's ``true_poses`` column stores it (ground truth)."""
    return {
        c: {"cube": [float(lay.cube_xy[i, 0]), float(lay.cube_xy[i, 1]), float(lay.cube_yaw[i])],
            "cylinder": [float(lay.cylinder_xy[i, 0]), float(lay.cylinder_xy[i, 1])]}
        for i, c in enumerate(lay.colors)
    }


class PandaSim:
    """The simulator, built once per process (renderer creation is slow): call :meth:`run`."""

    def __init__(self, config: PandaConfig | None = None) -> None:
        self.config = config or default_config()  # None: the default pipeline
        self.model = build_scene(self.config)
        self.data = mujoco.MjData(self.model)
        self.robot_model = build_robot_model(self.config)
        self.planner = MotionPlanner(self.robot_model, self.config)
        self.executor = Executor(self.model, self.config)
        self.cameras = Cameras(self.model, self.config.camera)
        self.appearance = Appearance(self.model, self.config)
        self._look: Draw | None = None
        self.colors = tuple(name for name, _ in self.config.scene.rgb)
        self.arm_qadr = np.array([int(self.model.joint(j).qposadr[0]) for j in C.ARM_JOINTS])
        self.finger_qadr = np.array([int(self.model.joint(j).qposadr[0]) for j in C.FINGER_JOINTS])

    @property
    def look_qpos(self) -> np.ndarray:
        return self.planner.look_q.copy()

    def layout(self, seed: int) -> tuple[Layout, str]:
        """Layout and target color of ``seed`` (stream ``[seed, 0]``)."""
        rng = np.random.default_rng([seed, 0])
        lay = sample_layout(self.config.scene, rng)
        target = self.colors[int(rng.integers(len(self.colors)))]
        return lay, target

    def reset(self, seed: int) -> tuple[Layout, str]:
        """Reset physics to ``seed``'s layout with the arm at the look pose (fingers open)."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        lay, target = self.layout(seed)
        apply_layout(m, d, lay, self.config.scene)
        set_grasp_target(m, self.config, target)
        d.qpos[self.arm_qadr] = self.planner.look_q
        d.qpos[self.finger_qadr] = self.config.executor.gripper_open
        self.executor.hold(d, self.planner.look_q, self.config.executor.gripper_open)
        # The seed's table tint and light (before mj_forward: it computes the lights' poses).
        self._look = self.appearance.apply(seed)
        mujoco.mj_forward(m, d)
        return lay, target

    def run(
        self,
        seed: int,
        image_transform: ImageTransform | None = None,
        detection_transform: DetectionTransform | None = None,
    ) -> EpisodeResult:
        """Play one round for ``seed``; ``image_transform(rgb, rng)`` corrupts the detection image.

        ``detection_transform(detections, target_color) -> detections`` perturbs detections
        before planning (controlled experiments). See the module docstring for the seeding
        and the counterfactual guarantee.
        """
        rnd = self.begin(seed, image_transform, detection_transform)
        rnd.advance(rnd.n_ticks)
        return rnd.result()

    def begin(
        self,
        seed: int,
        image_transform: ImageTransform | None = None,
        detection_transform: DetectionTransform | None = None,
    ) -> Round:
        """A round up to its plan: look, render, detect, plan; the arm has not moved.

        :meth:`Round.advance` executes it tick by tick (e.g. one plan segment at a time) and
        :meth:`Round.result` labels it; ``run`` is ``begin``, ``advance`` to the end,
        ``result``, so a round executed in pieces ends in the same state and label.
        """
        cfg = self.config
        seed = int(seed)
        timings: dict[str, float] = {}
        t_start = time.perf_counter()
        lay, target = self.reset(seed)
        m, d = self.model, self.data
        t0 = time.perf_counter()
        look = self._look
        clean = self.appearance.sensor(self.cameras.wrist_rgb(d), look)
        depth = self.cameras.wrist_depth(d)
        K = self.cameras.K
        T = self.cameras.wrist_pose(d)
        timings["render"] = time.perf_counter() - t0
        faulty = clean
        if image_transform is not None:
            faulty = image_transform(clean.copy(), np.random.default_rng([seed, 1]))
            faulty = np.asarray(faulty)
            if faulty.shape != clean.shape or faulty.dtype != np.uint8:
                raise InvalidParameterError(
                    f"image_transform must return a {clean.shape} uint8 image, got {faulty.shape} "
                    f"{faulty.dtype}; clip and cast with np.clip(x, 0, 255).astype(np.uint8)."
                )
        t0 = time.perf_counter()
        perc = detect(faulty, depth, K, T, cfg.perception, cfg.scene)
        dets = perc.detections
        if detection_transform is not None:
            dets = detection_transform(dict(dets), target)
        timings["perception"] = time.perf_counter() - t0
        info: dict[str, object] = {
            "miss_reasons": dict(perc.reasons),
            "layout_seed_stream": [seed, 0],
        }
        if look is not None:
            info["appearance"] = look.as_dict()
        det = dets.get(target)
        nan2, nan3 = np.full(2, np.nan), np.full(3, np.nan)
        pick_xyz, place_xyz = nan3.copy(), nan3.copy()
        if det is not None:
            pick_xyz, place_xyz = pick_place_points(det, cfg)
        pick_px = project(K, T, pick_xyz) if np.all(np.isfinite(pick_xyz)) else nan2.copy()
        place_px = project(K, T, place_xyz) if np.all(np.isfinite(place_xyz)) else nan2.copy()
        ik_targets = np.full((len(IK_NAMES), 7), np.nan)
        waypoints, wtimes, grip = np.zeros((0, 7)), np.zeros(0), np.zeros(0, dtype=np.int8)
        segment_ends = np.zeros(0)
        measurements = None
        t0 = time.perf_counter()
        plan = None
        grasp_yaw = float("nan")
        outcome = Outcome.PLAN_FAILURE
        if not cube_found(det):
            outcome = Outcome.GRASP_FAILURE
            info["reason"] = "target cube not detected: nothing to pick"
            measurements = measure(m, d, cfg, target, None)
        elif not cylinder_found(det):
            info["reason"] = "target cylinder not detected: no place point"
        else:
            plan = self.planner.plan_round(
                dets, target, np.random.default_rng([seed, 2]), cfg.executor
            )
            ik_targets = plan.ik_targets
            info["plan_stats"] = plan.solve_stats
            info["grasp_yaw"] = plan.grasp_yaw
            if plan.ok:
                grasp_yaw = float(plan.grasp_yaw)
            else:
                info["reason"] = plan.reason
        timings["plan"] = time.perf_counter() - t0
        run = None
        if plan is not None and plan.ok:
            waypoints, wtimes, grip, segment_ends = time_parameterize_segments(
                plan.segments, cfg.planner
            )
            run = self.executor.begin(d, waypoints, wtimes, grip, target)
        tgt_mask = perc.color_masks[target]
        partial = EpisodeResult(
            seed=seed,
            target_color=target,
            outcome=outcome,
            measurements=measurements,
            clean_rgb=clean,
            faulty_rgb=faulty,
            depth=depth,
            mask=masked_image(faulty, tgt_mask),
            color_masks=perc.color_masks,
            detections=dets,
            pick_xyz=pick_xyz,
            place_xyz=place_xyz,
            pick_px=pick_px,
            place_px=place_px,
            look_qpos=self.planner.look_q.copy(),
            camera_K=K.copy(),
            camera_pose=T,
            ik_names=IK_NAMES,
            ik_targets=ik_targets,
            waypoints=waypoints,
            waypoint_times=wtimes,
            gripper_commands=grip,
            true_poses=true_poses(lay),
            grasp_yaw=grasp_yaw,
            target_blobs=count_blobs(tgt_mask, cfg.perception),
            timings=timings,
            info=info,
        )
        return Round(self, partial, run, segment_ends, t_start)


class Round:
    """One round between its plan and its label (:meth:`PandaSim.begin`).

    ``partial`` holds everything that exists before the arm moves (images, detections, the
    plan); ``segment_ticks`` the control tick at which each plan segment ends. Rounds without
    a plan (a missed detection, a planning failure) have nothing to execute.
    """

    def __init__(self, sim: PandaSim, partial: EpisodeResult, run: ExecutionRun | None,
                 segment_ends: np.ndarray, t_start: float) -> None:
        self.sim = sim
        self.partial = partial
        self.run = run
        self._t_start = t_start
        self._execute_s = 0.0
        dt = run.dt if run is not None else 1.0
        # Tick k applies the reference at time k * dt: a segment ending at t is done after
        # ceil(t / dt) ticks; the last "segment" is the final settle (all ticks).
        ends = [min(run.n_ticks, int(np.ceil(t / dt - 1e-9))) for t in segment_ends] \
            if run is not None else []
        self.segment_ticks: tuple[int, ...] = tuple(ends) + ((run.n_ticks,) if run else ())

    @property
    def n_ticks(self) -> int:
        return 0 if self.run is None else self.run.n_ticks

    @property
    def tick(self) -> int:
        return 0 if self.run is None else self.run.tick

    @property
    def done(self) -> bool:
        return self.run is None or self.run.done

    def advance(self, n_ticks: int) -> None:
        """Execute up to ``n_ticks`` more control ticks (nothing when there is no plan)."""
        if self.run is None:
            return
        t0 = time.perf_counter()
        self.sim.executor.advance(self.sim.data, self.run, n_ticks)
        self._execute_s += time.perf_counter() - t0

    def advance_to(self, tick: int) -> None:
        self.advance(int(tick) - self.tick)

    def result(self) -> EpisodeResult:
        """The labelled round; it must have been executed to the end (:attr:`done`)."""
        if not self.done:
            raise InvalidParameterError(
                f"the round is at tick {self.tick} of {self.n_ticks}: advance it to the end "
                "before labelling it (abort = leave it unlabelled)"
            )
        p = self.partial
        timings = dict(p.timings)
        info = dict(p.info)
        measurements, outcome = p.measurements, p.outcome
        if self.run is not None:
            cfg, sim = self.sim.config, self.sim
            timings["execute"] = self._execute_s
            info["sim_time"] = self.run.log.sim_time
            info["physics_steps"] = self.run.log.steps
            measurements = measure(sim.model, sim.data, cfg, p.target_color, self.run.log)
            outcome = label(measurements, cfg)
        timings["total"] = time.perf_counter() - self._t_start
        return replace(p, outcome=outcome, measurements=measurements, timings=timings, info=info)


@functools.lru_cache(maxsize=2)
def _sim(config: PandaConfig) -> PandaSim:
    return PandaSim(config)


def run_episode(
    config: PandaConfig | None,
    seed: int,
    image_transform: ImageTransform | None = None,
    detection_transform: DetectionTransform | None = None,
) -> EpisodeResult:
    """Convenience: one round with a per-process cached :class:`PandaSim` for ``config``
    (None: the default pipeline, :func:`sim.panda.config.default_config`)."""
    return _sim(config or default_config()).run(seed, image_transform, detection_transform)
