"""Depth source -> persistent obstacle map -> primitive planner, and the paper's label.

:class:`Navigator` is what the flight loop plans with. ``planner.depth_source`` names the
depth it flies on:

* ``semidense``: :class:`~sim.forest.semidense.SemiDenseDepth` on the camera's grey image
  (the paper's deliberative system);
* ``stereo``: :class:`~sim.forest.stereo.StereoDepth` on the fpv / fpv_right pair (the
  labelled upper bound);
* ``true``: the rendered z-depth (the oracle);
* ``sparse``: the first version's GFTT + LK two-view points (their rays carve free space
  too).

Every source is fused into one :class:`~sim.forest.obstacle_map.ObstacleMap`. For the
monocular sources the unobserved cone ahead is occupied until observed *for the speed*:
``cone_run``, the chosen arc's known-free run before it enters the cone's unknown cells,
caps the flight speed (``speed * cone_run / map.cone_range``, at least ``map.cone_speed``
of it); stereo and true depth observe the cone.

**The paper's failure label** (:func:`trajectory_label`): perception has failed when it
cannot label the candidate trajectories correctly. Per frame the planner's choice on the
estimate and the best primitive on a map fused from rendered depth alone (same map code,
same cost) are compared: the frame is mislabelled when the chosen primitive collides on
the truth but not on the estimate (``"chosen"``), or the truly best primitive is judged
colliding on the estimate but not on the truth (``"best"``); "colliding" is the planner's
own P(collision) above 0.5 (with the default discount: a near-certain collision within
about a second).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from sim.forest.camera import CameraPose, backproject
from sim.forest.config import SimConfig
from sim.forest.depth_quality import band_mask
from sim.forest.obstacle_map import ObstacleMap, clearance_field
from sim.forest.perception import DepthEstimate
from sim.forest.planner import Plan, PrimitivePlanner
from sim.forest.semidense import SemiDenseDepth
from sim.forest.stereo import StereoDepth

MONOCULAR = ("semidense", "sparse")


class TrajectoryLabel(NamedTuple):
    failed: bool
    reason: str  # "", "chosen", "best"
    best: int  # best primitive on rendered depth
    p_true_chosen: float
    p_est_best: float


def camera_heading(pose: CameraPose) -> float:
    """World heading of the camera's optical axis [rad]."""
    return math.atan2(pose.R[1, 2], pose.R[0, 2])


def map_as_estimate(depth: np.ndarray, pose: CameraPose, K: np.ndarray) -> DepthEstimate:
    """A depth map's finite pixels as a :class:`DepthEstimate` (for the depth-quality label)."""
    v, u = np.nonzero(np.isfinite(depth))
    z = depth[v, u].astype(float)
    pts = backproject(np.stack([u, v, np.ones_like(u)], axis=1).astype(float), z,
                      np.linalg.inv(K), pose)
    return DepthEstimate(np.stack([u, v], axis=1).astype(float), z, pts, len(z), 0.0)


class Navigator:
    def __init__(
        self,
        cfg: SimConfig,
        K: np.ndarray,
        shape: tuple[int, int],
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        truth_map: bool = False,
    ) -> None:
        pc = cfg.planner
        self.cfg = cfg
        self.K = K
        self.source = pc.depth_source
        self.semidense = (
            SemiDenseDepth(cfg.semidense, K, shape) if self.source == "semidense" else None
        )
        self.stereo = StereoDepth(cfg.stereo, K) if self.source == "stereo" else None
        band = (pc.min_height, cfg.flight.altitude + pc.altitude_band)
        self.map = ObstacleMap(cfg.map, K, x_range, y_range, band)
        self.truth = (
            ObstacleMap(cfg.map, K, x_range, y_range, band)
            if truth_map and self.source != "true"
            else None
        )
        self.planner = PrimitivePlanner(pc)
        self.cone = self.source in MONOCULAR
        self.cone_run = math.inf  # the chosen arc's known-free run before the cone [m]
        # the side a boxed-in vehicle turns on the spot to (Plan.escape), kept until the
        # chosen arc runs free beyond planner.brake_from: hysteresis against yawing back
        # and forth on the spot
        self.escape = 0

    def band_mask(self, true_depth: np.ndarray, pose: CameraPose) -> np.ndarray:
        """The pixels of the planner's band (:func:`sim.forest.depth_quality.band_mask`)."""
        lo, hi = self.map.lo, self.map.hi
        return band_mask(true_depth, pose, self.K, min_height=lo, max_height=hi,
                         max_range=self.cfg.planner.length)

    def map_clearance(self, xy: np.ndarray, half: float = 2.0) -> float:
        """Distance [m] from ``xy`` to the nearest occupied cell of the vehicle's own map."""
        grid = self.map.occupied_near(np.asarray(xy, float), half)
        field = clearance_field(grid)
        r = int((xy[1] - grid.y0) / grid.resolution)
        c = int((xy[0] - grid.x0) / grid.resolution)
        return float(field[min(max(r, 0), field.shape[0] - 1), min(max(c, 0), field.shape[1] - 1)])

    @property
    def needs_right(self) -> bool:
        return self.source == "stereo"

    # -- state ---------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        return dict(
            sd=None if self.semidense is None else self.semidense.get_state(),
            map=self.map.get_state(),
            truth=None if self.truth is None else self.truth.get_state(),
            escape=self.escape,
        )

    def set_state(self, s: dict[str, Any]) -> None:
        if self.semidense is not None:
            self.semidense.set_state(s["sd"])
        self.map.set_state(s["map"])
        if self.truth is not None:
            self.truth.set_state(s["truth"])
        self.escape = s["escape"]

    def reset_perception(self) -> None:
        """A new start (after an intervention or maneuver): the depth filter restarts; the
        map stays (it is in the world frame)."""
        if self.semidense is not None:
            self.semidense.reset()
        self.escape = 0

    # -- per frame -----------------------------------------------------------------------
    def estimate(
        self, gray: np.ndarray, pose: CameraPose, gray_right: np.ndarray | None = None
    ) -> np.ndarray | None:
        """This frame's dense depth map for the semidense / stereo sources (else None)."""
        if self.semidense is not None:
            return self.semidense.update(gray, pose)
        if self.stereo is not None:
            assert gray_right is not None, "the stereo source needs the right image"
            return self.stereo.depth(gray, gray_right)
        return None

    def integrate(
        self,
        pose: CameraPose,
        est_depth: np.ndarray | None,
        true_depth: np.ndarray,
        sparse: DepthEstimate | None,
    ) -> None:
        if self.source == "true":
            self.map.integrate(true_depth, pose)
        elif self.source == "sparse":
            assert sparse is not None
            self.map.integrate_points(sparse.points, pose.t)
        else:
            assert est_depth is not None
            self.map.integrate(est_depth, pose)
        if self.truth is not None:
            self.truth.integrate(true_depth, pose)

    def _plan(
        self, m: ObstacleMap, cone: bool, pos: np.ndarray, heading: float, goal: float,
        cam: CameraPose, escape: int = 0,
    ) -> Plan:
        grid = m.occupied_near(
            pos, self.cfg.map.window, cam.t if cone else None, camera_heading(cam)
        )
        field = clearance_field(grid)
        plan = self.planner.plan_field(field, grid.x0, grid.y0, grid.resolution, pos, heading,
                                       goal, escape)
        self.cone_run = math.inf
        if grid.unobserved is not None:  # known-free run of the chosen arc into the cone
            c, s = math.cos(heading), math.sin(heading)
            pts = self.planner.prims.samples[plan.choice]
            wx = pos[0] + c * pts[:, 0] - s * pts[:, 1]
            wy = pos[1] + s * pts[:, 0] + c * pts[:, 1]
            col = np.clip(((wx - grid.x0) / grid.resolution).astype(int), 0,
                          grid.unobserved.shape[1] - 1)
            row = np.clip(((wy - grid.y0) / grid.resolution).astype(int), 0,
                          grid.unobserved.shape[0] - 1)
            inside = grid.unobserved[row, col]
            if inside.any():
                self.cone_run = float(self.planner.arc[int(inside.argmax())])
        return plan

    def plan(
        self, pos: np.ndarray, heading: float, goal_heading: float, cam: CameraPose
    ) -> tuple[Plan, TrajectoryLabel | None]:
        plan = self._plan(self.map, self.cone, pos, heading, goal_heading, cam, self.escape)
        assert plan.free_run is not None
        if plan.escape:
            self.escape = plan.escape
        elif plan.free_run[plan.choice] > self.cfg.planner.brake_from:
            self.escape = 0
        if self.truth is None:
            return plan, None
        ptrue = self.truth_plan(pos, heading, goal_heading, cam)
        assert ptrue is not None
        return plan, trajectory_label(plan, ptrue)

    def truth_plan(
        self, pos: np.ndarray, heading: float, goal_heading: float, cam: CameraPose
    ) -> Plan | None:
        """The plan :func:`trajectory_label` judges against: the best primitive on the map
        fused from rendered depth alone (the truth map; the own map when flying on rendered
        depth), without the unobserved cone or the escape hysteresis. None without one."""
        m = self.map if self.source == "true" else self.truth
        if m is None:
            return None
        run = self.cone_run
        ptrue = self._plan(m, False, pos, heading, goal_heading, cam)
        self.cone_run = run
        return ptrue


def trajectory_label(est: Plan, true: Plan, threshold: float = 0.5) -> TrajectoryLabel:
    """The paper's failure: were the chosen and the best primitive labelled correctly?"""
    c, b = est.choice, true.choice
    pc_true, pb_est = float(true.p_collision[c]), float(est.p_collision[b])
    reason = ""
    if pc_true > threshold and est.p_collision[c] <= threshold:
        reason = "chosen"
    elif pb_est > threshold and true.p_collision[b] <= threshold:
        reason = "best"
    return TrajectoryLabel(bool(reason), reason, b, pc_true, pb_est)
