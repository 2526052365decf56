"""Reference rules for a Panda dataset: how much of its failures a trivial cue explains.

Each rule maps a row's recorded columns (never its label) to a score, higher = more likely
to fail, and is scored by the F1 of its best threshold (``learn.metrics.best_f1_threshold``):

- (a) ``severity``: the fault parameter alone (blur K, noise sigma, motion streak length
  L), per fault type;
- (b) ``blob_count``: ``|blobs - 2|`` of the target color's HSV mask (a cube and a cylinder
  are two blobs; a wiped cube gives one, a fragmented mask more);
- (c) ``pick_place_px``: the planned pick and place points close together in the image
  (``-distance``; a missing point counts as closest);
- (d) ``missing``: the target cube or cylinder not detected, or no plan;
- ``oracle``: a geometric oracle that knows the true object poses (``true_poses``) and the
  planned grasp point, grasp yaw and place point; its score is the largest of five physical
  margins [m] (see :func:`oracle_margins`), positive = the geometry says it fails. Its
  tolerances come from the scene (cube size, finger opening and pad width, cylinder radius)
  and are not fitted; only the threshold on the final score is, as for every rule.

(a), (c) and the empty plan are ``bench.paper1.references``'s rules; :func:`rule_scores`
is its hook (``bench.reference_rules``) and adds (b), (d) and the oracle. ``f2f bench
rules FILES`` (:mod:`bench.bench_rules`) prints every rule's F1 per fault with a bootstrap
95 % CI.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from datagen import layout as L
from datagen.errors import DatasetError

# Finger geometry of assets/panda/panda.xml: each finger opens 0.04 m from the TCP, pads are
# 0.022 m wide (along the TCP x axis).
FINGER_OPEN_HALF = 0.04  # [m] inner pad face to TCP, fingers open
PAD_HALF_WIDTH = 0.011  # [m]
HAND_CLEARANCE = 0.045  # [m] finger/hand half extent around the TCP in the table plane
TABLE_CLEARANCE = 0.02  # [m] fingertips to table when the TCP is at the grasp depth
ABOVE_TOL = 0.012  # [m] TCP this much above the intended grasp height: pads miss the cube


@dataclass
class RuleColumns:
    """The columns the rules read, rows of several files concatenated; an optional column
    some file lacks is None (the rules that need it are skipped)."""

    fault_type: np.ndarray
    failure: np.ndarray
    waypoints_len: np.ndarray
    target: np.ndarray | None
    detections: list[dict] | None
    target_blobs: np.ndarray | None
    true_poses: list[dict] | None
    pick_xyz: np.ndarray | None
    place_xyz: np.ndarray | None
    grasp_yaw: np.ndarray | None
    cube_size: np.ndarray  # per row [m] (the file's config; PandaConfig's default without)
    cylinder_radius: np.ndarray
    table_height: np.ndarray
    grasp_depth: np.ndarray


def _blobs_from_masks(g: h5py.Group, min_px: int, connectivity: int) -> np.ndarray:
    """Blob counts from the stored masked images (files written before ``target_blobs``)."""
    import cv2

    out = np.empty(len(g[L.MASK]), dtype=np.int64)
    for i in range(len(out)):
        on = (np.asarray(g[L.MASK][i]).max(axis=2) > 0).astype(np.uint8)
        _, _, stats, _ = cv2.connectedComponentsWithStats(on, connectivity=connectivity)
        out[i] = int(np.sum(stats[1:, cv2.CC_STAT_AREA] >= min_px))
    return out


def _panda_config(f: h5py.File) -> dict:
    from sim.config import to_dict
    from sim.panda.config import PandaConfig

    default = to_dict(PandaConfig())
    try:
        cfg = json.loads(str(f.attrs[L.ATTR_CONFIG]))["panda"]
    except (KeyError, TypeError, ValueError):
        return default
    return {k: {**default[k], **cfg.get(k, {})} for k in default}


def load(paths: Sequence[str | Path]) -> RuleColumns:
    req: dict[str, list] = {"fault_type": [], "failure": [], "wlen": []}
    opt: dict[str, list] = {k: [] for k in ("target", "det", "blobs", "poses", "pick", "place",
                                            "yaw")}
    geo: dict[str, list] = {k: [] for k in ("cube", "radius", "table", "depth")}

    def col(g: h5py.Group, key: str, name: str, read: object) -> None:
        if name in g:
            opt[key].append(read(g[name]))  # type: ignore[operator]

    for path in paths:
        try:
            with h5py.File(path, "r") as f:
                g = f[L.SAMPLES]
                n = len(g[L.FAILURE])
                cfg = _panda_config(f)
                req["fault_type"].append(np.asarray(g[L.FAULT_TYPE].asstr()[:], dtype=object))
                req["failure"].append(np.asarray(g[L.FAILURE][:], dtype=bool))
                req["wlen"].append(np.asarray(g[L.WAYPOINTS_LEN][:]))
                col(g, "target", L.TARGET_COLOR,
                    lambda d: np.asarray(d.asstr()[:], dtype=object))
                col(g, "det", L.DETECTIONS, lambda d: [json.loads(s) for s in d.asstr()[:]])
                col(g, "pick", L.PICK_XYZ, lambda d: np.asarray(d[:], dtype=np.float64))
                col(g, "place", L.PLACE_XYZ, lambda d: np.asarray(d[:], dtype=np.float64))
                col(g, "poses", L.TRUE_POSES, lambda d: [json.loads(s) for s in d.asstr()[:]])
                col(g, "yaw", L.GRASP_YAW, lambda d: np.asarray(d[:], dtype=np.float64))
                perc = cfg["perception"]
                if L.TARGET_BLOBS in g:
                    opt["blobs"].append(np.asarray(g[L.TARGET_BLOBS][:], dtype=np.int64))
                elif L.MASK in g:
                    opt["blobs"].append(_blobs_from_masks(
                        g, int(perc["min_blob_px"]), int(perc["blob_connectivity"])))
                for key, val in (("cube", cfg["scene"]["cube_size"]),
                                 ("radius", cfg["scene"]["cylinder_radius"]),
                                 ("table", cfg["scene"]["table_height"]),
                                 ("depth", cfg["planner"]["grasp_depth"])):
                    geo[key].append(np.full(n, float(val)))
        except (OSError, KeyError, ValueError, TypeError) as e:
            raise DatasetError(f"{path}: cannot read the reference rules' columns ({e}); "
                               "check it with `f2f validate`") from None

    def full(key: str) -> Any:
        parts = opt[key]
        if len(parts) != len(paths):
            return None
        if isinstance(parts[0], list):
            return [x for p in parts for x in p]
        return np.concatenate(parts)

    cat = np.concatenate
    return RuleColumns(
        fault_type=cat(req["fault_type"]), failure=cat(req["failure"]),
        waypoints_len=cat(req["wlen"]), target=full("target"), detections=full("det"),
        target_blobs=full("blobs"), true_poses=full("poses"), pick_xyz=full("pick"),
        place_xyz=full("place"), grasp_yaw=full("yaw"),
        cube_size=cat(geo["cube"]), cylinder_radius=cat(geo["radius"]),
        table_height=cat(geo["table"]), grasp_depth=cat(geo["depth"]),
    )


def blob_count(c: RuleColumns) -> np.ndarray | None:
    if c.target_blobs is None:
        return None
    return np.abs(c.target_blobs - 2).astype(np.float64)


def missing(c: RuleColumns) -> np.ndarray | None:
    """1 where the target's cube or cylinder was not detected or nothing was planned."""
    if c.detections is None or c.target is None:
        return None
    out = (c.waypoints_len == 0).astype(np.float64)
    for i, (det, t) in enumerate(zip(c.detections, c.target)):
        d = det.get(t)
        if d is None or not (np.all(np.isfinite(d["cube_xyz"]))
                             and np.all(np.isfinite(d["cylinder_xyz"]))):
            out[i] = 1.0
    return out


def _wrap90(a: np.ndarray) -> np.ndarray:
    """Angle [rad] folded into [-pi/4, pi/4) (the cube's 90-degree symmetry)."""
    return (a + np.pi / 4) % (np.pi / 2) - np.pi / 4


NO_PLAN_MARGIN = 1.0  # [m] the oracle's margin of a round without a plan (it fails)
MARGINS = ("grasp_width", "grasp_closing", "grasp_height", "place_rim", "obstacle")


def oracle_margins(c: RuleColumns) -> dict[str, np.ndarray] | None:
    """Per row, five physical margins [m]; > 0: the geometry predicts a failure.

    With the true cube centre ``c`` (at the look pose), the planned TCP grasp point ``g``,
    grasp yaw (finger-closing axis ``a``; pad-width axis ``b``) and place point ``p``:

    - ``grasp_width``: ``|(c - g) . b| - (s/2 + pad half width)``: the pads miss the cube;
    - ``grasp_closing``: ``|(c - g) . a| + e_a - finger opening``, ``e_a`` the cube's half
      extent along ``a`` at its yaw error: a finger comes down on the cube;
    - ``grasp_height``: TCP below the table clearance, or above the cube's grasp band;
    - ``place_rim``: the farthest bottom corner of the cube from the true cylinder axis,
      minus the radius, with the cube centred on the closing axis by the fingers and
      carried at the grasp yaw to ``p`` (offset along ``b`` kept);
    - ``obstacle``: the hand's footprint at the grasp or the place point overlapping any
      other true object (other cubes, other cylinders; the target's own cylinder at grasp).
    """
    if (c.true_poses is None or c.grasp_yaw is None or c.target is None or c.pick_xyz is None
            or c.place_xyz is None):
        return None
    n = len(c.failure)
    out = {k: np.full(n, -1.0) for k in MARGINS}
    for i in range(n):
        if c.waypoints_len[i] == 0 or not np.all(np.isfinite(c.pick_xyz[i])):
            for k in MARGINS:
                out[k][i] = NO_PLAN_MARGIN
            continue
        poses, t = c.true_poses[i], str(c.target[i])
        s, radius = c.cube_size[i], c.cylinder_radius[i]
        cube = np.asarray(poses[t]["cube"], dtype=np.float64)
        cyl = np.asarray(poses[t]["cylinder"], dtype=np.float64)
        g, p, yaw = c.pick_xyz[i], c.place_xyz[i], c.grasp_yaw[i]
        a = np.array([np.cos(yaw), np.sin(yaw)])
        b = np.array([-np.sin(yaw), np.cos(yaw)])
        d = cube[:2] - g[:2]
        err = float(_wrap90(np.asarray(yaw - cube[2])))
        ext = s / 2 * (abs(np.cos(err)) + abs(np.sin(err)))
        out["grasp_width"][i] = abs(d @ b) - (s / 2 + PAD_HALF_WIDTH)
        out["grasp_closing"][i] = abs(d @ a) + ext - FINGER_OPEN_HALF
        z_table = c.table_height[i]
        z_want = z_table + s - c.grasp_depth[i]
        tcp_above_table = g[2] - z_table
        out["grasp_height"][i] = max(TABLE_CLEARANCE - tcp_above_table - 0.0,
                                     (g[2] - z_want) - ABOVE_TOL) if np.isfinite(g[2]) else 1.0
        centre = p[:2] + (d @ b) * b  # the fingers centre the cube along a
        corners = np.array([[sa, sb] for sa in (-1, 1) for sb in (-1, 1)]) * (s / 2)
        world = centre + corners[:, :1] * a + corners[:, 1:] * b
        out["place_rim"][i] = (float(np.max(np.linalg.norm(world - cyl[:2], axis=1))) - radius
                               if np.all(np.isfinite(p)) else NO_PLAN_MARGIN)
        obst = -1.0
        for color, pose in poses.items():
            for kind, xy in (("cube", pose["cube"][:2]), ("cylinder", pose["cylinder"][:2])):
                if color == t and kind == "cube":
                    continue
                half = s / np.sqrt(2) if kind == "cube" else radius
                for point, check in ((g, True), (p, not (color == t and kind == "cylinder"))):
                    if check and np.all(np.isfinite(point)):
                        dist = float(np.linalg.norm(point[:2] - np.asarray(xy)))
                        obst = max(obst, half + HAND_CLEARANCE - dist)
        out["obstacle"][i] = obst
    return out


def oracle(c: RuleColumns) -> np.ndarray | None:
    m = oracle_margins(c)
    if m is None:
        return None
    return np.max(np.stack([m[k] for k in MARGINS]), axis=0)


EXTRA_RULES = {"blob_count": blob_count, "missing": missing, "oracle": oracle}


def rule_scores(paths: Sequence[str | Path]) -> dict[str, np.ndarray]:
    """The hook of ``bench.paper1.references``: rule -> (n,) score for rows of ``paths``."""
    cols = load(paths)
    out: dict[str, np.ndarray] = {}
    for name, fn in EXTRA_RULES.items():
        score = fn(cols)
        if score is not None:
            out[name] = np.asarray(score, dtype=np.float64)
    return out


# Mechanisms, in the order they are attributed (the first that holds names a failure).
MECHANISMS = ("no_plan", "wrong_object", "depth_off_edge", "off_centre_grasp", "centroid_shift",
              "yaw_error", "place_point_off", "none_found")
SHIFT_MIN = 0.006  # [m] a centroid this far from the true cube centre is shifted
YAW_MIN_DEG = 20.0  # [deg] a grasp yaw this far from the cube's faces
DEPTH_MIN = 0.006  # [m] grasp height this far from the intended one


def mechanisms(c: RuleColumns) -> np.ndarray | None:
    """(n,) per row the first perception error of :data:`MECHANISMS` its plan shows (from
    true poses and the plan, not the outcome): ``wrong_object`` = the grasp point is
    farther than half a cube from the true cube (another blob, a merge, a spurious
    contour); ``depth_off_edge`` = the grasp height is off (depth read beside the top
    face); ``off_centre_grasp`` = the pads off-centre along their width by more than a
    quarter cube; ``centroid_shift`` = a smaller shift; ``yaw_error``; ``place_point_off``
    = the carried cube's corner outside the true cylinder's top; ``none_found`` = none of
    these (a failure from physics alone, e.g. a collision of the path)."""
    if (c.true_poses is None or c.grasp_yaw is None or c.target is None or c.pick_xyz is None
            or c.place_xyz is None):
        return None
    m = oracle_margins(c)
    assert m is not None
    out = np.empty(len(c.failure), dtype=object)
    for i in range(len(out)):
        if c.waypoints_len[i] == 0 or not np.all(np.isfinite(c.pick_xyz[i])):
            out[i] = "no_plan"
            continue
        t, s = str(c.target[i]), c.cube_size[i]
        cube = np.asarray(c.true_poses[i][t]["cube"], dtype=np.float64)
        g, yaw = c.pick_xyz[i], c.grasp_yaw[i]
        d = cube[:2] - g[:2]
        b = np.array([-np.sin(yaw), np.cos(yaw)])
        z_want = c.table_height[i] + s - c.grasp_depth[i]
        yaw_err = abs(float(np.degrees(_wrap90(np.asarray(yaw - cube[2])))))
        if np.linalg.norm(d) > s / 2:
            out[i] = "wrong_object"
        elif abs(g[2] - z_want) > DEPTH_MIN:
            out[i] = "depth_off_edge"
        elif abs(d @ b) > s / 4:
            out[i] = "off_centre_grasp"
        elif np.linalg.norm(d) > SHIFT_MIN:
            out[i] = "centroid_shift"
        elif yaw_err > YAW_MIN_DEG:
            out[i] = "yaw_error"
        elif m["place_rim"][i] > 0:
            out[i] = "place_point_off"
        else:
            out[i] = "none_found"
    return out
