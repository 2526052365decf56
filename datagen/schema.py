"""The HDF5 layout of a FAULT-to-FAILURE dataset (docs/dataset.md is its prose form).

One row per sample under ``/samples``; the first axis of every dataset is the sample index.
:func:`columns` lists every dataset with its per-sample shape and dtype; :func:`make_row`
turns one simulated sample into a row (a dict of numpy arrays / strings) that the writer
stores unchanged.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Literal

import h5py
import numpy as np

from datagen.errors import DatasetError
from sim.panda.types import OUTCOME_NAMES, EpisodeResult, Outcome

SCHEMA_VERSION = 1
SAMPLES = "samples"  # group of per-sample datasets

# Root attribute names.
ATTR_SCHEMA = "schema_version"
ATTR_N = "n_samples"
ATTR_CONFIG = "config"  # {"job": ..., "panda": ...} JSON
ATTR_JOB_KEY = "job_key"  # canonical JSON of what determines the sample bytes
ATTR_VERSIONS = "versions"  # package -> version JSON
ATTR_GIT = "git_commit"
ATTR_MJCF = "scene_mjcf"
ATTR_PRESET = "preset"
ATTR_SEED = "job_seed"
ATTR_SEED_RULE = "sample_seed_rule"
ATTR_CREATED = "created_utc"
ATTR_NAMES = "names"  # on outcome columns and ik_targets
ATTR_DETERMINISTIC = "deterministic"  # on every column: False for wall-clock timings

IK_NAMES = ("pregrasp", "grasp", "lift", "preplace", "place")

Kind = Literal["image", "array", "scalar", "str"]
STR_DTYPE = h5py.string_dtype("utf-8")


@dataclass(frozen=True)
class Column:
    """One per-sample dataset: ``/samples/<name>`` of shape ``(N, *shape)``."""

    name: str
    shape: tuple[int, ...]  # per-sample shape
    dtype: str  # numpy dtype name, or "str" for UTF-8 variable-length strings
    kind: Kind
    doc: str
    deterministic: bool = True  # False: wall-clock values, excluded from byte identity

    @property
    def h5_dtype(self) -> Any:
        return STR_DTYPE if self.dtype == "str" else np.dtype(self.dtype)

    def chunk_rows(self, n: int | None = None) -> int:
        """Rows per chunk: one sample per chunk for images, blocks for small columns."""
        rows = {"image": 1, "array": 32, "scalar": 1024, "str": 1024}[self.kind]
        return max(1, min(rows, n)) if n is not None else rows


def columns(height: int, width: int, wmax: int) -> tuple[Column, ...]:
    """Every ``/samples`` dataset for images of ``height x width`` and ``wmax`` waypoints."""
    img = (height, width, 3)
    f32 = "float32"
    return (
        Column("faulty_rgb", img, "uint8", "image",
               "wrist image after the fault (what detection saw)"),
        Column("clean_rgb", img, "uint8", "image", "the same frame without the fault"),
        Column("mask", img, "uint8", "image", "faulty_rgb where the target color's HSV mask is on"),
        Column("waypoints", (wmax, 7), f32, "array",
               "planned arm joint waypoints [rad], zero padded"),
        Column("waypoints_len", (), "int32", "scalar", "valid rows of waypoints"),
        Column("waypoint_times", (wmax,), f32, "array",
               "time of each waypoint from motion start [s]"),
        Column("gripper_commands", (wmax,), "uint8", "array", "0 open / 1 closed at each waypoint"),
        Column("ik_targets", (len(IK_NAMES), 7), f32, "array",
               "IK joint solutions [rad]; NaN if unsolved"),
        Column("look_qpos", (7,), f32, "array", "arm joints when the wrist image was taken [rad]"),
        Column("camera_K", (3, 3), f32, "array", "wrist camera intrinsics [px]"),
        Column("camera_pose", (4, 4), f32, "array",
               "world_T_camera at the look pose (OpenCV axes)"),
        Column("pick_xyz", (3,), f32, "array", "planned pick point, world [m]; NaN when missed"),
        Column("place_xyz", (3,), f32, "array", "planned place point, world [m]; NaN when missed"),
        Column("pick_px", (2,), f32, "array", "pick point in the wrist image (u, v) [px]"),
        Column("place_px", (2,), f32, "array", "place point in the wrist image (u, v) [px]"),
        Column("target_color", (), "str", "str", "color of the cube moved in this round"),
        Column("fault_type", (), "str", "str", "fault name in faults/ ('none' for clean)"),
        Column("fault_params", (), "str", "str", "the fault's parameters as JSON"),
        Column("severity", (), f32, "scalar", "severity level 1-5 for severity presets, else NaN"),
        Column("outcome", (), "int8", "scalar", "outcome code; attribute names: code -> name"),
        Column("failure", (), "bool", "scalar", "outcome != success"),
        Column("outcome_clean", (), "int8", "scalar",
               "outcome of the same seed with the clean image"),
        Column("failure_clean", (), "bool", "scalar", "outcome_clean != success"),
        Column("clean_rerun", (), "bool", "scalar",
               "True: outcome_clean was simulated; False: inferred (clean detections == faulty)"),
        Column("detections", (), "str", "str",
               "per color: pixel centroids and areas (JSON), null if missed"),
        Column("measured", (), "bool", "scalar",
               "False when the round never executed (plan failure)"),
        Column("offset_xy", (), f32, "scalar",
               "cube center to cylinder axis, horizontal, at the end [m]"),
        Column("max_corner_radius", (), f32, "scalar",
               "farthest cube bottom corner from the axis [m]"),
        Column("tilt_deg", (), f32, "scalar", "cube tilt from vertical, modulo symmetry [deg]"),
        Column("lift_height", (), f32, "scalar", "max rise of the cube while grasped [m]"),
        Column("cube_height", (), f32, "scalar", "final cube bottom height above the table [m]"),
        Column("on_cylinder", (), "bool", "scalar", "cube bottom on the cylinder top, in contact"),
        Column("max_contact_force", (), f32, "scalar", "largest unexpected contact force [N]"),
        Column("contact_pairs", (), "str", "str", "unexpected contacts 'geomA|geomB' (JSON list)"),
        Column("seed", (), "int64", "scalar", "the sample's own seed: regenerates the sample"),
        Column("sample_index", (), "int64", "scalar", "index i of the sample in its job"),
        Column("timings", (), "str", "str", "wall seconds per phase (JSON)", deterministic=False),
        Column("time_sample", (), "float64", "scalar",
               "wall seconds to produce the sample (fault, episode, counterfactual)",
               deterministic=False),
    )


MEASUREMENT_FIELDS = (
    "offset_xy", "max_corner_radius", "tilt_deg", "lift_height", "cube_height",
    "max_contact_force",
)


def outcome_code(outcome: Outcome) -> int:
    return OUTCOME_NAMES.index(outcome.value)


SUCCESS_CODE = OUTCOME_NAMES.index(Outcome.SUCCESS.value)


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
