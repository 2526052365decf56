"""The HDF5 layout of a FAULT-to-FAILURE dataset, declared once (docs/dataset.md is its
prose form): the group, every column's name, per-sample shape and dtype, and the attribute
names. ``datagen`` writes and checks files with it; ``learn`` and ``bench`` read them with it.

One row per sample under ``/samples``; the first axis of every dataset is the sample index.
Importing this module loads neither mujoco nor OMPL (its names come from
``sim.panda.constants`` and ``sim.panda.types``, which import neither).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import h5py
import numpy as np

from sim.panda.constants import IK_NAMES
from sim.panda.types import OUTCOME_NAMES, Outcome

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
# 16 hex of the SHA-256 of the source that made the samples (forest files:
# datagen.provenance.forest_fingerprint); not part of the job key
ATTR_SOURCE = "source_fingerprint"
ATTR_NAMES = "names"  # on outcome columns and ik_targets
ATTR_DETERMINISTIC = "deterministic"  # on every column: False for wall-clock timings

# The split index sets (robomimic's ``mask/<split>``): ``/mask/train``, ``/mask/val`` and
# ``/mask/test``, each a sorted int64 array of sample indices; together a partition of
# 0..N-1. The rule that draws them is datagen.splits (the one ``f2f train`` uses); its
# parameters are attributes of the group. A root group: ``/samples/mask`` is an image column.
MASK_GROUP = "mask"
SPLITS = ("train", "val", "test")
ATTR_SPLIT_RULE = "rule"  # on /mask: the function and arguments that drew the sets
ATTR_SPLIT_SEED = "split_seed"
ATTR_SPLIT_TEST_FRAC = "test_frac"
ATTR_SPLIT_VAL_FRAC = "val_frac"
ATTR_SPLIT_LABEL = "stratified_by"  # the /samples column the sets are stratified by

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
    # True: files written before the column existed lack it; readers treat it as absent
    # and validate does not ask for it (it checks it where present)
    optional: bool = False

    @property
    def h5_dtype(self) -> Any:
        return STR_DTYPE if self.dtype == "str" else np.dtype(self.dtype)

    def chunk_rows(self, n: int | None = None) -> int:
        """Rows per chunk: one sample per chunk for images, blocks for small columns."""
        rows = {"image": 1, "array": 32, "scalar": 1024, "str": 1024}[self.kind]
        return max(1, min(rows, n)) if n is not None else rows

# Column names (the datasets under /samples).
FAULTY_RGB = "faulty_rgb"
CLEAN_RGB = "clean_rgb"
MASK = "mask"
WAYPOINTS = "waypoints"
WAYPOINTS_LEN = "waypoints_len"
WAYPOINT_TIMES = "waypoint_times"
GRIPPER_COMMANDS = "gripper_commands"
IK_TARGETS = "ik_targets"
LOOK_QPOS = "look_qpos"
CAMERA_K = "camera_K"
CAMERA_POSE = "camera_pose"
PICK_XYZ = "pick_xyz"
PLACE_XYZ = "place_xyz"
PICK_PX = "pick_px"
PLACE_PX = "place_px"
TARGET_COLOR = "target_color"
FAULT_TYPE = "fault_type"
FAULT_PARAMS = "fault_params"
SEVERITY = "severity"
OUTCOME = "outcome"
FAILURE = "failure"
OUTCOME_CLEAN = "outcome_clean"
FAILURE_CLEAN = "failure_clean"
CLEAN_RERUN = "clean_rerun"
DETECTIONS = "detections"
MEASURED = "measured"
OFFSET_XY = "offset_xy"
MAX_CORNER_RADIUS = "max_corner_radius"
TILT_DEG = "tilt_deg"
LIFT_HEIGHT = "lift_height"
CUBE_HEIGHT = "cube_height"
ON_CYLINDER = "on_cylinder"
MAX_CONTACT_FORCE = "max_contact_force"
HAND_ROTATION_DEG = "hand_rotation_deg"
CONTACT_PAIRS = "contact_pairs"
SEED = "seed"
SAMPLE_INDEX = "sample_index"
TIMINGS = "timings"
TIME_SAMPLE = "time_sample"
# Ground truth and plan geometry for the reference rules (bench/reference_rules.py).
TRUE_POSES = "true_poses"
GRASP_YAW = "grasp_yaw"
TARGET_BLOBS = "target_blobs"

NO_FAULT = "none"  # fault_type of a clean sample
SUCCESS_CODE = OUTCOME_NAMES.index(Outcome.SUCCESS.value)  # outcome code of a success


def outcome_code(outcome: Outcome) -> int:
    """The stored code of ``outcome`` (its index in the columns' ``names`` attribute)."""
    return OUTCOME_NAMES.index(outcome.value)


# Columns whose ``names`` attribute lists what their codes or rows mean.
NAMED_COLUMNS: dict[str, tuple[str, ...]] = {
    OUTCOME: OUTCOME_NAMES, OUTCOME_CLEAN: OUTCOME_NAMES, IK_TARGETS: IK_NAMES,
}

def columns(height: int, width: int, wmax: int) -> tuple[Column, ...]:
    """Every ``/samples`` dataset for images of ``height x width`` and ``wmax`` waypoints."""
    img = (height, width, 3)
    f32 = "float32"
    return (
        Column(FAULTY_RGB, img, "uint8", "image",
               "wrist image after the fault (what detection saw)"),
        Column(CLEAN_RGB, img, "uint8", "image", "the same frame without the fault"),
        Column(MASK, img, "uint8", "image", "faulty_rgb where the target color's HSV mask is on"),
        Column(WAYPOINTS, (wmax, 7), f32, "array",
               "planned arm joint waypoints [rad], zero padded"),
        Column(WAYPOINTS_LEN, (), "int32", "scalar", "valid rows of waypoints"),
        Column(WAYPOINT_TIMES, (wmax,), f32, "array",
               "time of each waypoint from motion start [s]"),
        Column(GRIPPER_COMMANDS, (wmax,), "uint8", "array", "0 open / 1 closed at each waypoint"),
        Column(IK_TARGETS, (len(IK_NAMES), 7), f32, "array",
               "IK joint solutions [rad]; NaN if unsolved"),
        Column(LOOK_QPOS, (7,), f32, "array", "arm joints when the wrist image was taken [rad]"),
        Column(CAMERA_K, (3, 3), f32, "array", "wrist camera intrinsics [px]"),
        Column(CAMERA_POSE, (4, 4), f32, "array",
               "world_T_camera at the look pose (OpenCV axes)"),
        Column(PICK_XYZ, (3,), f32, "array", "planned pick point, world [m]; NaN when missed"),
        Column(PLACE_XYZ, (3,), f32, "array", "planned place point, world [m]; NaN when missed"),
        Column(PICK_PX, (2,), f32, "array", "pick point in the wrist image (u, v) [px]"),
        Column(PLACE_PX, (2,), f32, "array", "place point in the wrist image (u, v) [px]"),
        Column(TARGET_COLOR, (), "str", "str", "color of the cube moved in this round"),
        Column(FAULT_TYPE, (), "str", "str", "fault name in faults/ ('none' for clean)"),
        Column(FAULT_PARAMS, (), "str", "str", "the fault's parameters as JSON"),
        Column(SEVERITY, (), f32, "scalar", "severity level 1-5 for severity presets, else NaN"),
        Column(OUTCOME, (), "int8", "scalar", "outcome code; attribute names: code -> name"),
        Column(FAILURE, (), "bool", "scalar", "outcome != success"),
        Column(OUTCOME_CLEAN, (), "int8", "scalar",
               "outcome of the same seed with the clean image"),
        Column(FAILURE_CLEAN, (), "bool", "scalar", "outcome_clean != success"),
        Column(CLEAN_RERUN, (), "bool", "scalar",
               "True: outcome_clean was simulated; False: inferred (clean detections == faulty)"),
        Column(DETECTIONS, (), "str", "str",
               "per color: pixel centroids and areas (JSON), null if missed"),
        Column(MEASURED, (), "bool", "scalar",
               "False when the round never executed (plan failure)"),
        Column(OFFSET_XY, (), f32, "scalar",
               "cube center to cylinder axis, horizontal, at the end [m]"),
        Column(MAX_CORNER_RADIUS, (), f32, "scalar",
               "farthest cube bottom corner from the axis [m]"),
        Column(TILT_DEG, (), f32, "scalar", "cube tilt from vertical, modulo symmetry [deg]"),
        Column(LIFT_HEIGHT, (), f32, "scalar", "max rise of the cube while grasped [m]"),
        Column(CUBE_HEIGHT, (), f32, "scalar", "final cube bottom height above the table [m]"),
        Column(ON_CYLINDER, (), "bool", "scalar", "cube bottom on the cylinder top, in contact"),
        Column(MAX_CONTACT_FORCE, (), f32, "scalar", "largest unexpected contact force [N]"),
        Column(HAND_ROTATION_DEG, (), f32, "scalar",
               "largest rotation of the cube in the hand while grasped and lifted [deg]"),
        Column(CONTACT_PAIRS, (), "str", "str", "unexpected contacts 'geomA|geomB' (JSON list)"),
        Column(TRUE_POSES, (), "str", "str",
               "true layout at the look pose (JSON): per color cube [x, y, yaw] and cylinder "
               "axis [x, y] [m, rad]; never a predictor input"),
        Column(GRASP_YAW, (), f32, "scalar",
               "planned finger-closing axis yaw in world [rad]; NaN without a plan"),
        Column(TARGET_BLOBS, (), "int32", "scalar",
               "connected blobs (>= perception.min_blob_px) in the target color's HSV mask"),
        Column(SEED, (), "int64", "scalar", "the sample's own seed: regenerates the sample"),
        Column(SAMPLE_INDEX, (), "int64", "scalar", "index i of the sample in its job"),
        Column(TIMINGS, (), "str", "str", "wall seconds per phase (JSON)", deterministic=False),
        Column(TIME_SAMPLE, (), "float64", "scalar",
               "wall seconds to produce the sample (fault, episode, counterfactual)",
               deterministic=False),
    )
