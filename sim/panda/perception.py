"""HSV color perception (the paper's pipeline): masks, masked image, 3D detections.

For each color: ``cv2.inRange`` on HSV of the (possibly faulty) RGB image (optionally
median-filtered first) gives a mask; a morphological opening removes speckle (an optional
closing fills holes). Cube and cylinder of one color have the same color,
so they are told apart by height: every pixel is back-projected with the CLEAN depth and
camera intrinsics, and mask pixels within ``height_tol`` of the cube-top height or of the
cylinder-top height form the two top-face candidate masks. The largest connected
component of each that passes the area and shape checks is the detection; its 3D position
is the mean of its back-projected points (the top-face center). The cube yaw is the angle
of a min-area rectangle in the world xy plane, mod 90 deg: by default of the whole clean
depth top face (the connected cube-height region the RGB blob lies on), since a depth
camera sees the square outline whatever the RGB fault; with
``PerceptionConfig.yaw_from_depth=False``, of the RGB blob itself.

With ``PerceptionConfig.method="blob_centroid"`` the paper's naive RGB pipeline runs
instead: blob centroids of the color mask, depth read at the centroid (see
:func:`_detect_blob_centroid`). There a fault moves a detection (merged, eroded, spurious
blobs) far more often than it removes one, as on the paper's real robot.

A missed object is a result (NaN fields, or ``None`` for a color when both are missed),
never an exception. The faulty RGB decides what is detected; depth stays clean (the paper
injects faults into the RGB stream only).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from sim.panda.camera import backproject_pixels, height_map
from sim.panda.config import PerceptionConfig, SceneConfig
from sim.panda.types import Detection

_NAN2 = np.full(2, np.nan)
_NAN3 = np.full(3, np.nan)


@dataclass(frozen=True)
class PerceptionResult:
    color_masks: dict[str, np.ndarray]  # color -> (H, W) bool HSV mask after opening
    detections: dict[str, Detection | None]  # color -> detection (None: cube and cylinder missed)
    reasons: dict[str, str]  # "<color>_cube"/"<color>_cylinder" -> why it was rejected


def hsv_mask(hsv: np.ndarray, hue: tuple[int, int], cfg: PerceptionConfig) -> np.ndarray:
    """(H, W) uint8 {0, 255} mask of an HSV image for one hue interval (wrapping if lo > hi)."""
    lo, hi = hue
    if lo <= hi:
        m = cv2.inRange(hsv, (lo, cfg.s_min, cfg.v_min), (hi, 255, 255))
    else:
        m = cv2.bitwise_or(
            cv2.inRange(hsv, (lo, cfg.s_min, cfg.v_min), (179, 255, 255)),
            cv2.inRange(hsv, (0, cfg.s_min, cfg.v_min), (hi, 255, 255)),
        )
    if cfg.open_kernel_px > 1:
        k = cv2.getStructuringElement(cv2.MORPH_RECT, (cfg.open_kernel_px, cfg.open_kernel_px))
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, k)
    if cfg.close_kernel_px > 1:
        k = cv2.getStructuringElement(cv2.MORPH_RECT, (cfg.close_kernel_px, cfg.close_kernel_px))
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, k)
    return m


def _best_blob(
    band: np.ndarray, min_area: int, cfg: PerceptionConfig
) -> tuple[np.ndarray | None, str]:
    """Pixels (n, 2) [(u, v)] of the largest component passing the checks, or (None, why)."""
    x0, y0, bw, bh = cv2.boundingRect(band)  # components are searched inside this ROI only
    if bw == 0 or bh == 0:
        return None, "no pixels in color and height band"
    n, labels, stats, _ = cv2.connectedComponentsWithStats(
        band[y0 : y0 + bh, x0 : x0 + bw], connectivity=8
    )
    order = np.argsort(-stats[1:, cv2.CC_STAT_AREA]) + 1
    why = ""
    for lab in order:
        area = int(stats[lab, cv2.CC_STAT_AREA])
        if area < min_area:
            return None, why or f"largest blob {area} px < {min_area} px"
        x, y, w_, h_ = stats[lab, :4]
        vs, us = np.nonzero(labels[y : y + h_, x : x + w_] == lab)
        us, vs = us + x + x0, vs + y + y0
        pts = np.stack([us, vs], axis=1).astype(np.float32)
        (_, _), (w, h), _ = cv2.minAreaRect(cv2.convexHull(pts))
        w, h = max(w, 1.0), max(h, 1.0)
        fill = area / (w * h)
        aspect = max(w, h) / min(w, h)
        if fill < cfg.min_fill or aspect > cfg.max_aspect:
            why = why or (
                f"blob of {area} px failed shape check (fill {fill:.2f}, aspect {aspect:.2f})"
            )
            continue
        return pts.astype(np.int64), ""
    return None, why or "no blob passed"


def _yaw_mod90(xy: np.ndarray) -> float:
    """Yaw [rad] in (-pi/4, pi/4] of the min-area rectangle of world xy points."""
    (_, _), (_, _), ang = cv2.minAreaRect(cv2.convexHull(xy.astype(np.float32)))
    a = np.deg2rad(ang) % (np.pi / 2)
    if a > np.pi / 4:
        a -= np.pi / 2
    return float(a)


def _depth_face(
    faces: np.ndarray,
    blob: np.ndarray,
    K: np.ndarray,
    world_T_cam: np.ndarray,
    depth: np.ndarray,
    fallback: np.ndarray,
) -> np.ndarray:
    """World points (n, 3) of the cube-height depth component most of ``blob`` lies on."""
    labels = faces[blob[:, 1], blob[:, 0]]
    labels = labels[labels > 0]
    if labels.size == 0:
        return fallback
    lab = int(np.bincount(labels).argmax())
    vs, us = np.nonzero(faces == lab)
    return backproject_pixels(K, world_T_cam, depth, np.stack([us, vs], axis=1))


def _cube_yaw(
    blob: np.ndarray,
    pts: np.ndarray,
    faces: Callable[[], np.ndarray],
    K: np.ndarray,
    world_T_cam: np.ndarray,
    depth: np.ndarray,
    cfg: PerceptionConfig,
) -> float:
    """Cube yaw of a blob (pixels ``blob``, world points ``pts``); see the module docstring."""
    if cfg.yaw_from_depth:
        pts = _depth_face(faces(), blob, K, world_T_cam, depth, pts)
    return _yaw_mod90(pts[:, :2])


@dataclass(frozen=True)
class _Frame:
    """What every per-color detector reads besides the color's mask (one wrist frame)."""

    depth: np.ndarray  # (H, W) clean z-depth [m]
    height: np.ndarray  # (H, W) height above the table from the clean depth [m]
    K: np.ndarray  # (3, 3) intrinsics [px]
    world_T_cam: np.ndarray  # (4, 4)
    cfg: PerceptionConfig
    scene: SceneConfig
    faces: Callable[[], np.ndarray]  # components of the cube-height band (lazy)
    hsv: np.ndarray  # (H, W, 3) uint8 HSV of the detection image (after the median, if any)

    def backproject(self, px: np.ndarray) -> np.ndarray:
        """World points (n, 3) [m] of pixels (n, 2) [(u, v)] at the clean depth."""
        return backproject_pixels(self.K, self.world_T_cam, self.depth, px)

    def cube_yaw(self, blob: np.ndarray, pts: np.ndarray) -> float:
        return _cube_yaw(blob, pts, self.faces, self.K, self.world_T_cam, self.depth, self.cfg)


def _detect_blob_centroid(
    on: np.ndarray, fr: _Frame, color: str, reasons: dict[str, str]
) -> Detection | None:
    """The paper's naive RGB detector for one color mask (``method="blob_centroid"``).

    Every 8-connected blob of at least ``min_blob_px`` pixels is a candidate; the clean
    height at its (rounded) pixel centroid names it a cube (nearer ``cube_size``) or a
    cylinder (nearer ``cylinder_height``, which includes the table), and the largest of each
    kind is kept. When only one kind is seen, the color's largest blob stands for the other
    too (a detector that only knows colors has no better guess). The 3D point is the clean
    depth at the centroid pixel, back-projected: a blob merged by blur or eroded by noise
    gives a wrong point and a plan, not a missed detection.
    """
    cfg, scene = fr.cfg, fr.scene
    _, labels, stats, cents = cv2.connectedComponentsWithStats(
        on.astype(np.uint8), connectivity=cfg.blob_connectivity
    )
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = np.nonzero(areas >= cfg.min_blob_px)[0] + 1
    if keep.size == 0:
        why = f"no blob of >= {cfg.min_blob_px} px in the color mask"
        reasons[f"{color}_cube"] = reasons[f"{color}_cylinder"] = why
        return None
    h_img, w_img = on.shape
    uv = np.rint(cents[keep]).astype(np.int64)
    uv[:, 0] = np.clip(uv[:, 0], 0, w_img - 1)
    uv[:, 1] = np.clip(uv[:, 1], 0, h_img - 1)
    h = fr.height[uv[:, 1], uv[:, 0]]
    is_cube = np.abs(h - scene.cube_size) < np.abs(h - scene.cylinder_height)
    order = np.argsort(-stats[keep, cv2.CC_STAT_AREA], kind="stable")
    largest = int(order[0])
    cubes = [int(i) for i in order if is_cube[i]]
    cyls = [int(i) for i in order if not is_cube[i]]
    i_cube = cubes[0] if cubes else largest
    i_cyl = cyls[0] if cyls else largest
    if not cubes:
        reasons[f"{color}_cube"] = "no blob at cube height: the largest blob stands in"
    if not cyls:
        reasons[f"{color}_cylinder"] = "no blob at cylinder height: the largest blob stands in"

    def point(i: int) -> tuple[np.ndarray, np.ndarray]:
        px = uv[i : i + 1]
        return cents[keep[i]].astype(np.float64), fr.backproject(px)[0]

    cube_px, cube_xyz = point(i_cube)
    cyl_px, cyl_xyz = point(i_cyl)
    vs, us = np.nonzero(labels == keep[i_cube])
    blob = np.stack([us, vs], axis=1)
    return Detection(
        color=color,
        cube_px=cube_px,
        cube_xyz=cube_xyz,
        cube_yaw=fr.cube_yaw(blob, fr.backproject(blob)),
        cylinder_px=cyl_px,
        cylinder_xyz=cyl_xyz,
        cube_area_px=int(stats[keep[i_cube], cv2.CC_STAT_AREA]),
        cylinder_area_px=int(stats[keep[i_cyl], cv2.CC_STAT_AREA]),
    )


_Cand = tuple[np.ndarray, np.ndarray, np.ndarray, float, int]  # contour, uv, xyz, extent, area


def measured_contours(found: Sequence[np.ndarray], min_px: float
                      ) -> list[tuple[np.ndarray, float, dict[str, float]]]:
    """(contour, area, moments) of each contour of ``found`` (``cv2.findContours`` with
    ``CHAIN_APPROX_NONE``) whose area is at least ``min_px`` and whose ``m00`` is positive.
    A closed contour of n 8-connected points has a perimeter of at most n * sqrt(2), so by
    the isoperimetric inequality an area of at most n^2 / (2 pi): contours shorter than
    sqrt(2 pi min_px) points cannot qualify and are skipped unmeasured (salt noise leaves
    ~10^4 of them per mask, and measuring them was ~15 % of a noise sample's CPU)."""
    n_min = math.sqrt(2 * math.pi * max(min_px, 0.0))
    out = []
    for c in found:
        if len(c) < n_min:
            continue
        area = cv2.contourArea(c)
        if area < min_px:
            continue
        m = cv2.moments(c)
        if m["m00"] > 0:
            out.append((c, area, m))
    return out


def _contour_roles(
    on: np.ndarray, fr: _Frame, color: str, reasons: dict[str, str]
) -> tuple[_Cand | None, _Cand | None]:
    """The contours of one color mask taken for its cube and its cylinder (None: missed)."""
    cfg, scene, depth = fr.cfg, fr.scene, fr.depth
    found, _ = cv2.findContours(on.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    h_img, w_img = on.shape
    f = float(fr.K[0, 0])
    cands: list[_Cand] = []
    for c, area, m in measured_contours(found, cfg.min_blob_px):
        uv = np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])
        px = np.rint(uv).astype(np.int64)
        px[0], px[1] = np.clip(px[0], 0, w_img - 1), np.clip(px[1], 0, h_img - 1)
        xyz = fr.backproject(px[None])[0]
        (_, _), (rw, rh), _ = cv2.minAreaRect(c)
        extent = max(rw, rh) * float(depth[px[1], px[0]]) / f  # [m]
        cands.append((c, uv, xyz, extent, int(round(area))))
    if not cands:
        why = f"no contour of >= {cfg.min_blob_px} px in the color mask"
        reasons[f"{color}_cube"] = reasons[f"{color}_cylinder"] = why
        return None, None
    ext = np.array([x[3] for x in cands])
    fit_cube = np.abs(np.log(np.maximum(ext, 1e-4) / scene.cube_size))
    fit_cyl = np.abs(np.log(np.maximum(ext, 1e-4) / (2 * scene.cylinder_radius)))
    if len(cands) == 1:
        if fit_cube[0] <= fit_cyl[0]:
            reasons[f"{color}_cylinder"] = "one contour, cube-sized: no cylinder"
            return cands[0], None
        reasons[f"{color}_cube"] = "one contour, cylinder-sized: no cube"
        return None, cands[0]
    cost = fit_cube[:, None] + fit_cyl[None, :]
    np.fill_diagonal(cost, np.inf)
    i_cube, i_cyl = (int(v) for v in np.unravel_index(int(np.argmin(cost)), cost.shape))
    return cands[i_cube], cands[i_cyl]


def _contour_detection(
    on: np.ndarray, fr: _Frame, color: str, cube: _Cand | None, cyl: _Cand | None
) -> Detection | None:
    """The Detection of a color from the contours taken for its cube and cylinder."""
    if cube is None and cyl is None:
        return None
    cube_px, cube_xyz, cube_yaw, cube_area = _NAN2.copy(), _NAN3.copy(), float("nan"), 0
    cyl_px, cyl_xyz, cyl_area = _NAN2.copy(), _NAN3.copy(), 0
    if cube is not None:
        c, cube_px, cube_xyz, _, cube_area = cube
        blob_mask = np.zeros(on.shape, np.uint8)
        cv2.drawContours(blob_mask, [c], -1, 1, thickness=-1)
        vs, us = np.nonzero(blob_mask & on.astype(np.uint8))
        blob = np.stack([us, vs], axis=1)
        cube_yaw = fr.cube_yaw(blob, fr.backproject(blob))
    if cyl is not None:
        _, cyl_px, cyl_xyz, _, cyl_area = cyl
    return Detection(
        color=color, cube_px=np.asarray(cube_px, dtype=np.float64), cube_xyz=cube_xyz,
        cube_yaw=cube_yaw, cylinder_px=np.asarray(cyl_px, dtype=np.float64),
        cylinder_xyz=cyl_xyz, cube_area_px=cube_area, cylinder_area_px=cyl_area,
    )


def _inside(cand: _Cand, other: _Cand | None) -> bool:
    """True when ``other``'s image point lies in or on ``cand``'s contour."""
    if other is None:
        return False
    u, v = (float(x) for x in other[1])
    return cv2.pointPolygonTest(cand[0], (u, v), False) >= 0


def _detect_contours(
    on: np.ndarray, fr: _Frame, color: str, reasons: dict[str, str]
) -> tuple[Detection | None, np.ndarray]:
    """The paper's detector for one color mask (``method="contours"``, see the config).

    Contours at ``s_min``; with ``retry_s_min`` a missed role is retried once below it.

    The retry runs the same contour and role rule on the color's mask at the lower bound
    and fills only the roles the first pass missed; a filled contour that contains the kept
    role's image point (the same object, grown) is refused. Returns the detection and the
    color's mask: the first pass's, with the filled contour's retry pixels added.
    """
    cfg = fr.cfg
    cube, cyl = _contour_roles(on, fr, color, reasons)
    if (cube is not None and cyl is not None) or not 0 < cfg.retry_s_min < cfg.s_min:
        return _contour_detection(on, fr, color, cube, cyl), on
    low = hsv_mask(fr.hsv, dict(cfg.hue)[color], replace(cfg, s_min=cfg.retry_s_min)) > 0
    low_reasons: dict[str, str] = {}
    r_cube, r_cyl = _contour_roles(low, fr, color, low_reasons)
    out = on.copy()
    filled: list[tuple[str, _Cand]] = []
    if cube is None and r_cube is not None and not _inside(r_cube, cyl):
        cube = r_cube
        filled.append(("cube", r_cube))
    if cyl is None and r_cyl is not None and not _inside(r_cyl, cube):
        cyl = r_cyl
        filled.append(("cylinder", r_cyl))
    for role, cand in filled:
        region = np.zeros(on.shape, np.uint8)
        cv2.drawContours(region, [cand[0]], -1, 1, thickness=-1)
        out |= (region > 0) & low
        reasons[f"{color}_{role}"] = (
            f"missed at s >= {cfg.s_min}; found at the retry's s >= {cfg.retry_s_min} "
            "(low confidence)"
        )
    for role in ("cube", "cylinder"):
        key = f"{color}_{role}"
        if (cube if role == "cube" else cyl) is None and key in low_reasons:
            reasons[key] = f"{reasons.get(key, '')}; retry at s >= {cfg.retry_s_min}: " \
                f"{low_reasons[key]}".lstrip("; ")
    return _contour_detection(out, fr, color, cube, cyl), out


def detect(
    rgb: np.ndarray,
    depth: np.ndarray,
    K: np.ndarray,
    world_T_cam: np.ndarray,
    cfg: PerceptionConfig,
    scene: SceneConfig,
) -> PerceptionResult:
    """Masks and detections of every color in one wrist image (see module docstring)."""
    src = cv2.medianBlur(rgb, cfg.median_px) if cfg.median_px > 1 else rgb
    hsv = cv2.cvtColor(src, cv2.COLOR_RGB2HSV)
    height = height_map(K, world_T_cam, depth) - scene.table_height  # (H, W) [m], clean depth
    cube_band = np.abs(height - scene.cube_size) < cfg.height_tol
    cyl_band = np.abs(height - scene.cylinder_height) < cfg.height_tol

    @functools.cache
    def faces() -> np.ndarray:  # components of the cube-height band, computed on first use
        return np.asarray(cv2.connectedComponents(cube_band.astype(np.uint8), connectivity=8)[1])

    fr = _Frame(depth, height, K, world_T_cam, cfg, scene, faces, hsv)
    per_color = {"blob_centroid": _detect_blob_centroid}
    masks: dict[str, np.ndarray] = {}
    dets: dict[str, Detection | None] = {}
    reasons: dict[str, str] = {}
    for color, hue in cfg.hue:
        m = hsv_mask(hsv, hue, cfg)
        on = m > 0
        masks[color] = on
        if cfg.method == "contours":
            dets[color], masks[color] = _detect_contours(on, fr, color, reasons)
            continue
        if cfg.method in per_color:
            dets[color] = per_color[cfg.method](on, fr, color, reasons)
            continue
        cube_pts, why_cube = _best_blob(
            (on & cube_band).astype(np.uint8), cfg.min_cube_area_px, cfg
        )
        cyl_pts, why_cyl = _best_blob(
            (on & cyl_band).astype(np.uint8), cfg.min_cylinder_area_px, cfg
        )
        if cube_pts is None:
            reasons[f"{color}_cube"] = why_cube
        if cyl_pts is None:
            reasons[f"{color}_cylinder"] = why_cyl
        if cube_pts is None and cyl_pts is None:
            dets[color] = None
            continue
        if cube_pts is not None:
            p = backproject_pixels(K, world_T_cam, depth, cube_pts)
            cube_px, cube_xyz = cube_pts.mean(axis=0), p.mean(axis=0)
            cube_yaw = _cube_yaw(cube_pts, p, faces, K, world_T_cam, depth, cfg)
            cube_area = len(cube_pts)
        else:
            cube_px, cube_xyz, cube_yaw, cube_area = _NAN2.copy(), _NAN3.copy(), float("nan"), 0
        if cyl_pts is not None:
            q = backproject_pixels(K, world_T_cam, depth, cyl_pts)
            cyl_px, cyl_xyz, cyl_area = cyl_pts.mean(axis=0), q.mean(axis=0), len(cyl_pts)
        else:
            cyl_px, cyl_xyz, cyl_area = _NAN2.copy(), _NAN3.copy(), 0
        dets[color] = Detection(
            color=color,
            cube_px=cube_px,
            cube_xyz=cube_xyz,
            cube_yaw=cube_yaw,
            cylinder_px=cyl_px,
            cylinder_xyz=cyl_xyz,
            cube_area_px=cube_area,
            cylinder_area_px=cyl_area,
        )
    return PerceptionResult(color_masks=masks, detections=dets, reasons=reasons)


def count_blobs(mask: np.ndarray, cfg: PerceptionConfig) -> int:
    """Connected blobs (``blob_connectivity``) of at least ``min_blob_px`` pixels in a mask."""
    _, _, stats, _ = cv2.connectedComponentsWithStats(
        np.asarray(mask, dtype=np.uint8), connectivity=cfg.blob_connectivity
    )
    return int(np.sum(stats[1:, cv2.CC_STAT_AREA] >= cfg.min_blob_px))


def masked_image(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: ``rgb`` where ``mask`` is on, black elsewhere."""
    return np.where(mask[..., None], rgb, 0).astype(np.uint8)


def cube_found(det: Detection | None) -> bool:
    return det is not None and bool(np.all(np.isfinite(det.cube_xyz)))


def cylinder_found(det: Detection | None) -> bool:
    return det is not None and bool(np.all(np.isfinite(det.cylinder_xyz)))
