"""A persistent world-frame 2-D obstacle map fused across frames (log-odds occupancy).

The planner's obstacles live in a horizontal slab: ``min_height`` .. ``altitude +
altitude_band``. Each frame, the depth map (whatever its source) is back-projected on a
pixel grid (every ``stride`` pixels); every point gives

* a **hit** in its cell when it lies in the slab (log-odds ``+hit``), and
* **free space** along its ray: the ray's samples that lie in the slab, from the camera up
  to ``free_margin`` short of the point and at most ``max_free_range`` far, lower their
  cells' log-odds by ``free``.

Log-odds are clamped to ``[-clamp, clamp]`` so the map changes its mind when evidence
does. A cell is *occupied* with log-odds above ``occupied``, *known free* below
``-known``, else *unknown*.

**The unobserved cone** (the monocular blind spot at the focus of expansion): a forward
wedge of half-angle ``cone_deg`` from ``cone_min`` to ``cone_range`` in front of the camera.
:meth:`ObstacleMap.occupied_near` returns its unknown cells (``LocalGrid.unobserved``); the
flight treats them as occupied *for its speed*: it may fly into the cone only as fast as
the known-free run along its arc allows (:class:`~sim.forest.navigation.Navigator`), so the
depth filter gets more frames per metre of approach where it is blind. Making them
obstacles of the cost does not work: every arc starts at the cone's apex, so inflated by
the robot radius they block all 78 alike (tried: P = 0.71 for every arc, the heading terms
chose straight, three too-close in 58 m on tuning seed 3) and, with braking on them, the
vehicle never starts (no motion, no parallax, never observed).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np

from sim.forest.camera import CameraPose, backproject
from sim.forest.config import MapConfig


class LocalGrid(NamedTuple):
    occupied: np.ndarray  # (rows=y, cols=x) bool
    x0: float  # world x of column 0's left edge [m]
    y0: float  # world y of row 0's lower edge [m]
    resolution: float
    unobserved: np.ndarray | None = None  # (rows, cols) bool: unknown cells of the cone



def touched_counts(hit_idx: np.ndarray, free_idx: np.ndarray,
                   width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cells, hits, frees): the flat indices (ascending) of the cells one fusion touches
    and how many hits and free-space samples fall in each (float32), counted over the
    touched cells' bounding box of the map (``width`` columns) only: the work scales with the
    rays, not with the map (a 500 m route's map has ~1.5 M cells). The same as np.unique's
    cells with bincounts of its inverse (tested), ~2.5x faster (no sort)."""
    rows, cols = np.divmod(np.concatenate([hit_idx, free_idx]), width)
    r0, c0 = int(rows.min()), int(cols.min())
    w = int(cols.max()) - c0 + 1
    n = (int(rows.max()) - r0 + 1) * w
    loc = (rows - r0) * w + (cols - c0)
    n_hit = np.bincount(loc[: len(hit_idx)], minlength=n)
    n_free = np.bincount(loc[len(hit_idx) :], minlength=n)
    k = np.flatnonzero(n_hit + n_free)
    cells = (k // w + r0) * width + (k % w + c0)
    return cells, n_hit[k].astype(np.float32), n_free[k].astype(np.float32)


class ObstacleMap:
    def __init__(
        self,
        cfg: MapConfig,
        K: np.ndarray,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        band: tuple[float, float],
    ) -> None:
        self.cfg = cfg
        self.K = np.asarray(K, float)
        self.Kinv = np.linalg.inv(self.K)
        self.res = cfg.resolution
        self.x0, self.y0 = float(x_range[0]), float(y_range[0])
        self.shape = (
            int(math.ceil((y_range[1] - y_range[0]) / self.res)),
            int(math.ceil((x_range[1] - x_range[0]) / self.res)),
        )
        self.lo, self.hi = band
        self.L = np.zeros(self.shape, np.float32)
        self._rays: dict[tuple[int, int], np.ndarray] = {}

    # -- state for branching -------------------------------------------------------------
    def get_state(self) -> np.ndarray:
        return self.L.copy()

    def set_state(self, L: np.ndarray) -> None:
        self.L = L.copy()

    def reset(self) -> None:
        self.L[:] = 0.0

    # -- update --------------------------------------------------------------------------
    def _cells(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = np.floor((x - self.x0) / self.res).astype(np.int64)
        r = np.floor((y - self.y0) / self.res).astype(np.int64)
        ok = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        return (r * self.shape[1] + c)[ok], ok

    def _pixel_rays(self, shape: tuple[int, int]) -> np.ndarray:
        s = self.cfg.stride
        if shape not in self._rays:
            v, u = np.mgrid[s // 2 : shape[0] : s, s // 2 : shape[1] : s]
            uv1 = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=1).astype(float)
            self._rays[shape] = uv1
        return self._rays[shape]

    def integrate(self, depth: np.ndarray, pose: CameraPose) -> None:
        """Fuse one z-depth map (h, w) [m], NaN where unknown, seen from ``pose``."""
        cfg = self.cfg
        s = cfg.stride
        uv1 = self._pixel_rays(depth.shape)
        z = depth[s // 2 :: s, s // 2 :: s].ravel()
        ok = np.isfinite(z) & (z > 0.05)
        if not ok.any():
            return
        self.integrate_points(backproject(uv1[ok], z[ok].astype(float), self.Kinv, pose), pose.t)

    def integrate_points(self, P: np.ndarray, origin: np.ndarray) -> None:
        """Fuse world points (m, 3) [m] seen from ``origin``: hits, and free space along
        each ray (see module docstring)."""
        cfg = self.cfg
        P = np.asarray(P, float).reshape(-1, 3)
        if len(P) == 0:
            return
        hit_idx, free_idx, scale = self.ray_cells(P, np.asarray(origin, float))
        if len(hit_idx) + len(free_idx) == 0:
            return
        cells, n_hit, n_free = touched_counts(hit_idx, free_idx, self.shape[1])
        # rays through a cell vote against the points in it (scaled to all rays when only
        # a subset carved): a false match in front of a far surface (SGBM's near patches)
        # is outvoted by the rays that see past it, a trunk's face is not (its rays stop)
        n_free *= scale
        hits = (n_hit > 0) & (n_hit >= cfg.free_vote * n_free)
        free = (n_free > 0) & ~hits
        L = self.L.ravel()  # a view: updated in place
        upd = L[cells]
        upd[free] -= cfg.free
        upd[hits] += cfg.hit
        L[cells] = np.clip(upd, -cfg.clamp, cfg.clamp)

    def ray_cells(self, P: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """The cells of one fusion: flat indices of the points in the slab (hits), of the
        free-space samples along each ray short of its point (an even subset of at most
        ``max_free_rays`` rays), and the factor that scales the subset's votes to all rays."""
        cfg = self.cfg
        dirs = P - origin
        inb = (P[:, 2] > self.lo) & (P[:, 2] < self.hi)
        hit_idx, _ = self._cells(P[inb, 0], P[inb, 1])
        rng = np.linalg.norm(dirs, axis=1)
        unit = dirs / np.maximum(rng, 1e-9)[:, None]
        stop = np.minimum(rng - cfg.free_margin, cfg.max_free_range)
        steps = np.arange(0.0, cfg.max_free_range, self.res)
        use = stop > 0
        idx = np.flatnonzero(use)
        if len(idx) > cfg.max_free_rays:  # carving is the map's cost: an even subset
            use[:] = False
            use[idx[:: int(math.ceil(len(idx) / cfg.max_free_rays))]] = True
        S = steps[None, :]
        u = unit[use]
        # the samples origin + unit * s (m rays, k steps): height first, x and y only where
        # a sample is short of its point and in the slab (the same arithmetic per sample)
        qz = origin[2] + u[:, 2, None] * S  # (m, k)
        m = (S < stop[use, None]) & (qz > self.lo) & (qz < self.hi)
        ray, step = np.nonzero(m)
        sm = steps[step]
        free_idx, _ = self._cells(origin[0] + u[ray, 0] * sm, origin[1] + u[ray, 1] * sm)
        return hit_idx, free_idx, len(P) / max(int(use.sum()), 1)

    # -- queries -------------------------------------------------------------------------
    def local(self, center: np.ndarray, half: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Log-odds and the window's origin: a (2 half)^2 m window around ``center``."""
        k = int(round(half / self.res))
        c = int(math.floor((center[0] - self.x0) / self.res))
        r = int(math.floor((center[1] - self.y0) / self.res))
        win = np.zeros((2 * k, 2 * k), np.float32)
        r0, r1 = max(r - k, 0), min(r + k, self.shape[0])
        c0, c1 = max(c - k, 0), min(c + k, self.shape[1])
        if r1 > r0 and c1 > c0:
            win[r0 - (r - k) : r1 - (r - k), c0 - (c - k) : c1 - (c - k)] = self.L[r0:r1, c0:c1]
        outside = np.ones_like(win, bool)
        if r1 > r0 and c1 > c0:
            outside[r0 - (r - k) : r1 - (r - k), c0 - (c - k) : c1 - (c - k)] = False
        x0 = self.x0 + (c - k) * self.res
        y0 = self.y0 + (r - k) * self.res
        return win, outside, x0, y0

    def occupied_near(
        self, center: np.ndarray, half: float, cam_pos: np.ndarray | None = None,
        cam_heading: float = 0.0,
    ) -> LocalGrid:
        """Occupied cells in a window around ``center``; with ``cam_pos``, also the unknown
        cells of the unobserved cone in front of the camera (``unobserved``, see module)."""
        cfg = self.cfg
        win, outside, x0, y0 = self.local(center, half)
        occ = (win > cfg.occupied) | outside
        if cam_pos is not None and cfg.cone_range > 0:
            rows, cols = win.shape
            yy = y0 + (np.arange(rows) + 0.5)[:, None] * self.res - cam_pos[1]
            xx = x0 + (np.arange(cols) + 0.5)[None, :] * self.res - cam_pos[0]
            c, s = math.cos(cam_heading), math.sin(cam_heading)
            fwd = c * xx + s * yy
            lat = -s * xx + c * yy
            cone = (fwd > cfg.cone_min) & (fwd < cfg.cone_range) & (
                np.abs(lat) < fwd * math.tan(math.radians(cfg.cone_deg))
            )
            return LocalGrid(occ, x0, y0, self.res, cone & ~occ & (win > -cfg.known))
        return LocalGrid(occ, x0, y0, self.res)


def clearance_field(grid: LocalGrid) -> np.ndarray:
    """Distance [m] from each cell of the window to the nearest occupied cell."""
    free = np.where(grid.occupied, 0, 255).astype(np.uint8)
    if free.all():
        return np.full(free.shape, 1e3, np.float32)
    return cv2.distanceTransform(free, cv2.DIST_L2, 5) * grid.resolution
