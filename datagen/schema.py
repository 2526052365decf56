"""One simulated sample as a dataset row: :func:`make_row` turns an episode into a dict of
numpy arrays and strings that the writer stores unchanged, :func:`check_row` checks it
against the layout (:mod:`datagen.layout` declares the columns, their shapes and dtypes).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from datagen.errors import DatasetError
from datagen.layout import (  # the layout's names are re-exported for datagen.schema's callers
    ATTR_CONFIG,
    ATTR_CREATED,
    ATTR_DETERMINISTIC,
    ATTR_GIT,
    ATTR_JOB_KEY,
    ATTR_MJCF,
    ATTR_N,
    ATTR_NAMES,
    ATTR_PRESET,
    ATTR_SCHEMA,
    ATTR_SEED,
    ATTR_SEED_RULE,
    ATTR_VERSIONS,
    IK_NAMES,
    OUTCOME_NAMES,
    SAMPLES,
    SCHEMA_VERSION,
    SUCCESS_CODE,
    Column,
    columns,
    outcome_code,
)
from sim.panda.types import EpisodeResult, Outcome

__all__ = [
    "ATTR_CONFIG", "ATTR_CREATED", "ATTR_DETERMINISTIC", "ATTR_GIT", "ATTR_JOB_KEY", "ATTR_MJCF",
    "ATTR_N", "ATTR_NAMES", "ATTR_PRESET", "ATTR_SCHEMA", "ATTR_SEED", "ATTR_SEED_RULE",
    "ATTR_VERSIONS", "IK_NAMES", "OUTCOME_NAMES", "SAMPLES", "SCHEMA_VERSION", "SUCCESS_CODE",
    "Column", "MEASUREMENT_FIELDS", "check_row", "columns", "detections_json", "make_row",
    "outcome_code",
]

MEASUREMENT_FIELDS = (
    "offset_xy", "max_corner_radius", "tilt_deg", "lift_height", "cube_height",
    "max_contact_force", "hand_rotation_deg",
)


def _json(value: Any) -> str:
    return json.dumps(value, sort_keys=True)


def _padded(a: np.ndarray, wmax: int, tail: tuple[int, ...], dtype: str) -> np.ndarray:
    out = np.zeros((wmax, *tail), dtype=dtype)
    out[: len(a)] = a
    return out


def _xy(a: Any) -> list[float]:
    return [float(v) for v in np.asarray(a, dtype=np.float64).ravel()]


def detections_json(res: EpisodeResult) -> str:
    """The detections of one episode as canonical JSON (pixel centroids, areas, world xyz)."""
    out: dict[str, Any] = {}
    for color in sorted(res.detections):
        d = res.detections[color]
        out[color] = None if d is None else {
            "cube_px": _xy(d.cube_px), "cube_xyz": _xy(d.cube_xyz), "cube_yaw": float(d.cube_yaw),
            "cylinder_px": _xy(d.cylinder_px), "cylinder_xyz": _xy(d.cylinder_xyz),
            "cube_area_px": int(d.cube_area_px), "cylinder_area_px": int(d.cylinder_area_px),
        }
    return _json(out)


def make_row(
    res: EpisodeResult,
    *,
    outcome_clean: Outcome,
    clean_rerun: bool,
    fault_type: str,
    fault_params: dict[str, Any],
    severity: float,
    sample_index: int,
    wmax: int,
    time_sample: float,
) -> dict[str, Any]:
    """One dataset row from the faulty episode ``res`` and its counterfactual outcome.

    Raises:
        DatasetError: the episode planned more than ``wmax`` waypoints (rerun with a
            larger ``--wmax``).
    """
    n_wp = len(res.waypoints)
    if n_wp > wmax:
        raise DatasetError(
            f"sample {sample_index} (seed {res.seed}) planned {n_wp} waypoints, more than "
            f"--wmax {wmax}; rerun with --wmax {max(2 * wmax, n_wp)} (and --overwrite)"
        )
    m = res.measurements
    meas = {f: (float(getattr(m, f)) if m is not None else math.nan) for f in MEASUREMENT_FIELDS}
    f32 = np.float32
    row: dict[str, Any] = {
        "faulty_rgb": np.ascontiguousarray(res.faulty_rgb, dtype=np.uint8),
        "clean_rgb": np.ascontiguousarray(res.clean_rgb, dtype=np.uint8),
        "mask": np.ascontiguousarray(res.mask, dtype=np.uint8),
        "waypoints": _padded(np.asarray(res.waypoints, dtype=f32).reshape(n_wp, 7), wmax, (7,),
                             "float32"),
        "waypoints_len": np.int32(n_wp),
        "waypoint_times": _padded(np.asarray(res.waypoint_times, dtype=f32), wmax, (), "float32"),
        "gripper_commands": _padded(np.asarray(res.gripper_commands).astype(np.uint8), wmax, (),
                                    "uint8"),
        "ik_targets": np.asarray(res.ik_targets, dtype=f32).reshape(len(IK_NAMES), 7),
        "look_qpos": np.asarray(res.look_qpos, dtype=f32),
        "camera_K": np.asarray(res.camera_K, dtype=f32),
        "camera_pose": np.asarray(res.camera_pose, dtype=f32),
        "pick_xyz": np.asarray(res.pick_xyz, dtype=f32),
        "place_xyz": np.asarray(res.place_xyz, dtype=f32),
        "pick_px": np.asarray(res.pick_px, dtype=f32),
        "place_px": np.asarray(res.place_px, dtype=f32),
        "target_color": str(res.target_color),
        "fault_type": fault_type,
        "fault_params": _json(fault_params),
        "severity": f32(severity),
        "outcome": np.int8(outcome_code(res.outcome)),
        "failure": np.bool_(res.outcome.failure),
        "outcome_clean": np.int8(outcome_code(outcome_clean)),
        "failure_clean": np.bool_(outcome_clean.failure),
        "clean_rerun": np.bool_(clean_rerun),
        "detections": detections_json(res),
        "measured": np.bool_(m is not None),
        **{k: f32(v) for k, v in meas.items()},
        "on_cylinder": np.bool_(bool(m.on_cylinder) if m is not None else False),
        "contact_pairs": _json(list(m.contact_pairs) if m is not None else []),
        "true_poses": _json(res.true_poses),
        "grasp_yaw": f32(res.grasp_yaw),
        "target_blobs": np.int32(res.target_blobs),
        "seed": np.int64(res.seed),
        "sample_index": np.int64(sample_index),
        "timings": _json({k: float(v) for k, v in res.timings.items()}),
        "time_sample": np.float64(time_sample),
    }
    return row


def check_row(row: dict[str, Any], cols: tuple[Column, ...]) -> None:
    """Raise :class:`DatasetError` when ``row`` does not match the columns' shapes."""
    for c in cols:
        if c.name not in row:
            raise DatasetError(f"row lacks column {c.name!r} (schema {SCHEMA_VERSION})")
        if c.dtype != "str" and np.shape(row[c.name]) != c.shape:
            raise DatasetError(
                f"column {c.name!r}: shape {np.shape(row[c.name])}, schema says {c.shape}; "
                "the image size or --wmax of the config does not match the simulator's output"
            )
