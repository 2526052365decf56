"""Receding-horizon planning over a library of 78 motion primitives (the paper's Sec. III-B).

Primitives are constant-curvature arcs of length ``length`` whose end heading changes by
evenly spaced angles in [-max_turn, +max_turn]. Each frame the planner rasterizes obstacle
points (from the estimated depth, fused over the last ``memory_frames`` frames, or from
the true depth in survey mode) within ``altitude_band`` of the flight altitude and above
``min_height`` (ground and undergrowth lie lower) into a 2-D occupancy grid in the
vehicle's heading frame (a cell is occupied when it and its neighbours hold ``min_hits``
points), computes the distance to the nearest
occupied cell with ``cv2.distanceTransform``, and scores every primitive by the paper's
weighted sum:

    cost = w_collision * P(collision) + w_heading * |heading change| / pi
           + w_goal * |end heading - goal heading| / pi

where P(collision) is, with ``collision="max"`` (the first version), the largest over the
primitive's samples of a logistic function of the clearance ``(distance - robot_radius) /
sigma``. With ``collision="discounted"`` (the default) each sample's probability is first
weighted by ``exp(-t / tau)``, ``t`` the time the vehicle needs to reach it at the flight
speed: a trunk 0.5 m ahead weighs ~0.8, one at the arc's end (4 s) ~0.07, so in a forest
where nearly every 6 m arc touches something the planner still tells the arc that hits a
trunk in a second from the one that might in four (and re-plans 16 times a second).
:meth:`PrimitivePlanner.plan_field` scores the primitives on a clearance field in the world
frame (the persistent :class:`~sim.forest.obstacle_map.ObstacleMap`); :meth:`plan` builds
the field from points in the heading frame, as the first version did.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np

from sim.errors import PlanningError
from sim.forest.config import PlannerConfig


def wrap(a: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


class Primitives(NamedTuple):
    turn: np.ndarray  # (n,) end-heading change [rad]
    curvature: np.ndarray  # (n,) [1/m]
    samples: np.ndarray  # (n, s, 2) sample points in the start frame (x forward, y left) [m]


def make_primitives(cfg: PlannerConfig) -> Primitives:
    if cfg.n_primitives < 2 or cfg.length <= 0:
        raise PlanningError("planner needs n_primitives >= 2 and length > 0 (defaults: 78, 6 m)")
    turn = np.radians(np.linspace(-cfg.max_turn_deg, cfg.max_turn_deg, cfg.n_primitives))
    kappa = turn / cfg.length
    s = np.linspace(cfg.length / cfg.samples, cfg.length, cfg.samples)
    pts = np.zeros((cfg.n_primitives, cfg.samples, 2))
    for i, k in enumerate(kappa):
        if abs(k) < 1e-9:
            pts[i, :, 0] = s
        else:
            pts[i, :, 0] = np.sin(k * s) / k
            pts[i, :, 1] = (1 - np.cos(k * s)) / k
    return Primitives(turn, kappa, pts)


class Plan(NamedTuple):
    choice: int  # chosen primitive
    curvature: float  # [1/m]
    cost: np.ndarray  # (n,)
    p_collision: np.ndarray  # (n,)
    # (n,) arc length to each primitive's first sample with undiscounted p > 0.5 (inf:
    # none) [m]: what the flight brakes on (time to collision = free_run / speed)
    free_run: np.ndarray | None = None
    # the side a boxed-in vehicle turns on the spot to (-1: right, arc 0; +1: left, the last
    # arc; 0: not boxed in): pass it back to the next plan, which keeps it while still boxed
    escape: int = 0


class PrimitivePlanner:
    def __init__(self, cfg: PlannerConfig) -> None:
        self.cfg = cfg
        self.prims = make_primitives(cfg)
        fwd, half = cfg.extent
        self.back = 2.0  # grid starts this far behind the vehicle [m]
        self.skip = int(
            np.searchsorted(
                np.linspace(cfg.length / cfg.samples, cfg.length, cfg.samples), cfg.robot_radius
            )
        )
        arc = np.linspace(cfg.length / cfg.samples, cfg.length, cfg.samples)
        self.arc = arc
        self.discount = np.exp(-arc / (cfg.speed * cfg.tau))  # t = arc / speed
        self.shape = (
            int(round(2 * half / cfg.resolution)),
            int(round((fwd + self.back) / cfg.resolution)),
        )

    def distance_field(self, pts_local: np.ndarray) -> np.ndarray:
        """Distance [m] from each grid cell to the nearest occupied cell; (rows=y, cols=x)."""
        cfg = self.cfg
        free = np.full(self.shape, 255, np.uint8)
        if len(pts_local):
            c = np.floor((pts_local[:, 0] + self.back) / cfg.resolution).astype(int)
            r = np.floor((pts_local[:, 1] + cfg.extent[1]) / cfg.resolution).astype(int)
            ok = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
            # A cell is occupied with min_hits points in it or its 8 neighbours: trunks
            # collect many, a stray mis-triangulated point does not block the way.
            hits = np.zeros(self.shape, np.float32)
            np.add.at(hits, (r[ok], c[ok]), 1.0)
            hits = np.asarray(cv2.boxFilter(hits, -1, (3, 3), normalize=False))
            free[hits >= cfg.min_hits] = 0
        if free.all():
            return np.full(self.shape, 1e3, np.float32)
        return cv2.distanceTransform(free, cv2.DIST_L2, 5) * cfg.resolution

    def plan(
        self,
        points_world: np.ndarray,
        pos: np.ndarray,
        heading: float,
        goal_heading: float,
        altitude: float,
    ) -> Plan:
        """Choose a primitive from ``pos``/``heading`` given obstacle points (m, 3) [m]."""
        cfg = self.cfg
        pts = np.asarray(points_world, float).reshape(-1, 3)
        pts = pts[(np.abs(pts[:, 2] - altitude) < cfg.altitude_band) & (pts[:, 2] > cfg.min_height)]
        c, s = math.cos(heading), math.sin(heading)
        d = pts[:, :2] - np.asarray(pos, float)[:2]
        local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
        field = self.distance_field(local)
        samp = self.prims.samples
        col = np.floor((samp[..., 0] + self.back) / cfg.resolution).astype(int)
        row = np.floor((samp[..., 1] + cfg.extent[1]) / cfg.resolution).astype(int)
        inside = (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])
        dist = np.where(
            inside,
            field[np.clip(row, 0, self.shape[0] - 1), np.clip(col, 0, self.shape[1] - 1)],
            1e3,
        )
        return self.score(dist, heading, goal_heading)

    def plan_field(
        self,
        field: np.ndarray,
        x0: float,
        y0: float,
        res: float,
        pos: np.ndarray,
        heading: float,
        goal_heading: float,
        escape: int = 0,
    ) -> Plan:
        """Choose a primitive on a world-frame clearance field [m] (rows = y, cols = x) of
        ``res`` cells whose cell (0, 0) has its lower-left corner at (x0, y0); ``escape``:
        the last plan's (:meth:`score`)."""
        c, s = math.cos(heading), math.sin(heading)
        sx, sy = self.prims.samples[..., 0], self.prims.samples[..., 1]
        wx = pos[0] + c * sx - s * sy
        wy = pos[1] + s * sx + c * sy
        col = np.floor((wx - x0) / res).astype(int)
        row = np.floor((wy - y0) / res).astype(int)
        inside = (row >= 0) & (row < field.shape[0]) & (col >= 0) & (col < field.shape[1])
        dist = np.where(
            inside,
            field[np.clip(row, 0, field.shape[0] - 1), np.clip(col, 0, field.shape[1] - 1)],
            0.0,  # beyond the window: unknown, not free
        )
        return self.score(dist, heading, goal_heading, escape)

    def score(
        self, dist: np.ndarray, heading: float, goal_heading: float, escape: int = 0
    ) -> Plan:
        """The paper's weighted cost from each primitive's sample clearances (n, s) [m].

        ``escape``: the side the previous plan turned on the spot to (``Plan.escape``); a
        vehicle still boxed in keeps turning to it (without it, the side chosen anew every
        frame flipped as the vehicle turned, and it stood still, yawing back and forth)."""
        cfg = self.cfg
        clearance = (dist - cfg.robot_radius) / cfg.sigma
        p = 1.0 / (1.0 + np.exp(np.clip(clearance, -50, 50)))
        hit = p[:, self.skip :] > 0.5
        first = np.where(hit.any(axis=1), hit.argmax(axis=1) + self.skip, -1)
        free_run = np.where(first >= 0, self.arc[np.maximum(first, 0)], np.inf)
        if cfg.collision == "discounted":
            p = p * self.discount[None, :]
        p = p[:, self.skip :].max(axis=1)  # the first samples lie where the vehicle already is
        turn = self.prims.turn
        goal_err = np.abs(wrap(heading + turn - goal_heading))
        cost = (
            cfg.w_collision * p
            + cfg.w_heading * np.abs(turn) / math.pi
            + cfg.w_goal * goal_err / math.pi
        )
        i = int(np.argmin(cost))
        side = 0
        if free_run[i] <= cfg.stop_at:  # (the flight stops at a free run of stop_at)
            # only an arc that runs free beyond stop_at moves the vehicle: a longer run that
            # is still within stop_at stops it too, and on a near-straight arc it then stood
            # still until the stall intervention (held-out stereo seed 6005: the cheapest arc
            # at 0.75 m, the straight ones at exactly 1.0 m, chosen frame after frame); a
            # vehicle already turning on the spot keeps turning until an arc runs free
            # beyond stop_at
            if free_run.max() > cfg.stop_at:
                # the cheapest arc is blocked within stop_at and the weighted sum cannot tell
                # the arcs apart (all near the same saturated P): take the longest free run
                # (ties: the cheapest), which the braking vehicle turns onto
                best = np.flatnonzero(free_run == free_run.max())
                i = int(best[np.argmin(cost[best])])
            else:
                # every arc is blocked within stop_at (they diverge little in the first
                # metre): the sharpest arc on the less colliding side, on which the stopped
                # vehicle turns on the spot until an arc clears (else it would stand still)
                side = escape or (-1 if p[0] <= p[-1] else 1)
                i = 0 if side < 0 else len(p) - 1
        return Plan(i, float(self.prims.curvature[i]), cost, p, free_run, side)
