"""Response features from the vehicle's own obstacle map at the alarm: which side is free.

The failure response picks one of four maneuvers (:mod:`sim.forest.maneuvers`): rotate left
or right by 45 deg on the spot, or translate 0.5 m left or right. Which rotation recovers
depends on what the camera sees after turning, and the vehicle already has a picture of
that: the persistent log-odds map its planner flies on (:mod:`sim.forest.obstacle_map`,
fused from its *own* depth estimate, not from ground truth). :func:`map_features` reads it
in the vehicle frame at the alarm, a pure function of the map and the pose.

Rays fan out from the vehicle every ``STEP_DEG`` (bearing 0 = the heading, positive =
left, counter-clockwise), sampled every ``RANGE_STEP`` from ``R_MIN`` to ``R_MAX``. Each
sample is *occupied* (log-odds above ``map.occupied``, or outside the map: the flight
area's fence, as the planner counts it), *unknown* (neither occupied nor known free, i.e.
log-odds above ``-map.known``) or known free. Per side, two sectors: *inner* (bearing 0 to
37.5 deg, the half of today's view on that side) and *outer* (37.5 to 82.5 deg, what a
45 deg rotation brings into view; the camera's horizontal field of view is ~75 deg). Per
sector: the occupied and the unknown fraction of its samples, and the mean over its rays
of the first occupied sample's range divided by ``R_MAX`` (1 when the ray runs free); per
side also the lateral clearance (nearest occupied sample within 0.5 m fore and aft, out
to ``LAT_MAX``, over ``LAT_MAX``), the translations' direction.

The 16 columns (:data:`MAP_FEATURE_NAMES`): 7 left-minus-right differences (antisymmetric:
mirroring the map about the heading negates them exactly, since the right side's samples
are the left side's with the lateral offset negated, in the same order), the same 7 as
left-plus-right means (symmetric), and two of the forward rays (|bearing| < 7.5 deg): mean
first-hit range and unknown fraction.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
import numpy.typing as npt

from sim.forest.obstacle_map import ObstacleMap

STEP_DEG: Final = 2.5  # ray spacing [deg]; rays at (k + 0.5) * STEP_DEG on each side
INNER_DEG: Final = 37.5  # inner sector: bearing 0 .. 37.5 deg
OUTER_DEG: Final = 82.5  # outer sector: 37.5 .. 82.5 deg (a 45 deg turn's new view)
FORWARD_DEG: Final = 7.5  # forward rays: |bearing| < 7.5 deg
R_MIN: Final = 0.25  # first range sample [m]
R_MAX: Final = 8.0  # rays end here [m] (the map's free-space carving reaches 8 m)
RANGE_STEP: Final = 0.1  # [m], the map's cell
LAT_MAX: Final = 2.0  # lateral clearance reaches this far [m]
LAT_FWD: Final = 0.5  # ... within this far fore and aft [m]
WINDOW_HALF: Final = 9.0  # half size of the map window read [m] (>= R_MAX, LAT_MAX)

_SIDED: Final = ("occ_inner", "unknown_inner", "hit_inner", "occ_outer", "unknown_outer",
                 "hit_outer", "lateral_clearance")
MAP_FEATURE_NAMES: Final[tuple[str, ...]] = (
    *(f"{n}_left_minus_right" for n in _SIDED), *(f"{n}_mean" for n in _SIDED),
    "hit_forward", "unknown_forward")
MAP_FEATURE_DIM: Final = len(MAP_FEATURE_NAMES)  # 16
ANTISYMMETRIC: Final = slice(0, len(_SIDED))  # the left-minus-right columns

_BEAR = np.radians((np.arange(int(round(OUTER_DEG / STEP_DEG))) + 0.5) * STEP_DEG)  # (33,)
_RANGE = R_MIN + RANGE_STEP * np.arange(int(round((R_MAX - R_MIN) / RANGE_STEP)))  # (78,)
_INNER = _BEAR < math.radians(INNER_DEG)
_FORWARD = _BEAR < math.radians(FORWARD_DEG)
# left side's samples in the vehicle frame (forward, left) [m], (rays, ranges)
_RAY_FWD = np.cos(_BEAR)[:, None] * _RANGE[None, :]
_RAY_LAT = np.sin(_BEAR)[:, None] * _RANGE[None, :]
_LAT = RANGE_STEP * (np.arange(int(round(LAT_MAX / RANGE_STEP))) + 0.5)  # (20,) [m]
_LAT_F = RANGE_STEP * np.arange(-int(round(LAT_FWD / RANGE_STEP)),
                                int(round(LAT_FWD / RANGE_STEP)) + 1)  # (11,) [m]
_BOX_FWD = np.broadcast_to(_LAT_F[None, :], (len(_LAT), len(_LAT_F)))
_BOX_LAT = np.broadcast_to(_LAT[:, None], (len(_LAT), len(_LAT_F)))


def _classify(L: np.ndarray, outside: np.ndarray, x0: float, y0: float, res: float,
              pos: np.ndarray, c: float, s: float, fwd: np.ndarray, lat: np.ndarray,
              occupied: float, known: float) -> tuple[np.ndarray, np.ndarray]:
    """(occupied, unknown) bool arrays of the vehicle-frame samples (fwd, lat) [m]."""
    wx = pos[0] + c * fwd - s * lat
    wy = pos[1] + s * fwd + c * lat
    col = np.floor((wx - x0) / res).astype(np.int64)
    row = np.floor((wy - y0) / res).astype(np.int64)
    inside = (row >= 0) & (row < L.shape[0]) & (col >= 0) & (col < L.shape[1])
    r, k = np.clip(row, 0, L.shape[0] - 1), np.clip(col, 0, L.shape[1] - 1)
    lo = L[r, k]
    occ = ~inside | outside[r, k] | (lo > occupied)
    return occ, ~occ & (lo > -known)


def _first_hit(occ: np.ndarray) -> np.ndarray:
    """Per ray (rows of rays x ranges ``occ``): the range of its first occupied sample
    [m], ``R_MAX`` when it runs free."""
    return np.where(occ.any(axis=1), _RANGE[np.argmax(occ, axis=1)], R_MAX)


def _side(occ: np.ndarray, unk: np.ndarray, box: np.ndarray) -> np.ndarray:
    """The 7 statistics of one side: rays x ranges samples ``occ``/``unk``, lateral box."""
    first = _first_hit(occ) / R_MAX
    lat_hit = box.any(axis=1)
    clear = (float(_LAT[np.argmax(lat_hit)]) if lat_hit.any() else LAT_MAX) / LAT_MAX
    i, o = _INNER, ~_INNER
    return np.array([occ[i].mean(), unk[i].mean(), first[i].mean(),
                     occ[o].mean(), unk[o].mean(), first[o].mean(), clear])


def map_features_window(L: npt.ArrayLike, outside: npt.ArrayLike, x0: float, y0: float,
                        res: float, pos: npt.ArrayLike, heading: float,
                        occupied: float = 1.0, known: float = 0.25) -> np.ndarray:
    """(16,) float32 map features (module doc) of a log-odds window ``L`` (rows = y, cols =
    x) with origin ``(x0, y0)`` [m], cell ``res`` [m] and ``outside`` (cells beyond the
    map: occupied), seen from ``pos`` (x, y [m]) with heading ``heading`` [rad]. Samples
    off the window count as occupied."""
    L = np.asarray(L, np.float32)
    out = np.asarray(outside, bool)
    p = np.asarray(pos, float)
    c, s = math.cos(heading), math.sin(heading)
    sides = []
    for sign in (1.0, -1.0):  # left, then right: the same samples, lateral offset negated
        occ, unk = _classify(L, out, x0, y0, res, p, c, s, _RAY_FWD, sign * _RAY_LAT,
                             occupied, known)
        box, _ = _classify(L, out, x0, y0, res, p, c, s, _BOX_FWD, sign * _BOX_LAT,
                           occupied, known)
        sides.append((_side(occ, unk, box), occ, unk))
    (left, occ_l, unk_l), (right, occ_r, unk_r) = sides
    fw_occ = np.concatenate([occ_l[_FORWARD], occ_r[_FORWARD]])
    fw_unk = np.concatenate([unk_l[_FORWARD], unk_r[_FORWARD]])
    feats = np.concatenate([left - right, (left + right) / 2.0,
                            [_first_hit(fw_occ).mean() / R_MAX, fw_unk.mean()]])
    return feats.astype(np.float32)


def map_features(m: ObstacleMap, pos: npt.ArrayLike, heading: float) -> np.ndarray:
    """(16,) float32 features (module doc) of the obstacle map ``m`` seen from ``pos``
    (x, y[, z] [m]) with body heading ``heading`` [rad]: its window of ``WINDOW_HALF``
    around ``pos`` (:meth:`ObstacleMap.local`), thresholds from its config."""
    p = np.asarray(pos, float)[:2]
    win, outside, x0, y0 = m.local(p, WINDOW_HALF)
    return map_features_window(win, outside, x0, y0, m.res, p, heading, m.cfg.occupied,
                               m.cfg.known)
