"""Result types of one Panda color-match episode (the contract datagen and learn rely on).

Shapes and units are in the comments. Images are (H, W, 3) uint8 RGB, H=480, W=640 by
default; world coordinates are meters in the MuJoCo world frame (z up, table top at
``SceneConfig.table_height``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np


class Outcome(str, Enum):
    """Ground-truth outcome of one round, from simulator state (never from fault size)."""

    SUCCESS = "success"  # cube resting on its cylinder, footprint fully inside the top circle
    INACCURATE_PLACE = "inaccurate_place"  # resting on top of its cylinder, not fully inside
    PLACE_FAILURE = "place_failure"  # lifted, but not on its cylinder after release
    GRASP_FAILURE = "grasp_failure"  # cube never lifted (missed, or nothing detected to pick)
    COLLISION = "collision"  # unexpected robot contact with table or other objects
    PLAN_FAILURE = "plan_failure"  # IK or the motion planner found no solution in time

    @property
    def failure(self) -> bool:
        return self is not Outcome.SUCCESS


OUTCOME_NAMES: tuple[str, ...] = tuple(o.value for o in Outcome)  # index = stored int code


@dataclass(frozen=True)
class Detection:
    """One color's detection in the wrist image (from the possibly faulty RGB, clean depth)."""

    color: str
    cube_px: np.ndarray  # (2,) float (u, v) pixel centroid of the cube blob
    cube_xyz: np.ndarray  # (3,) world position of the cube's top-face center [m]
    cube_yaw: float  # [rad] in (-pi/4, pi/4], cube symmetric under 90 deg
    cylinder_px: np.ndarray  # (2,) float (u, v)
    cylinder_xyz: np.ndarray  # (3,) world position of the cylinder's top-face center [m]
    cube_area_px: int
    cylinder_area_px: int


@dataclass(frozen=True)
class OutcomeMeasurements:
    """Simulator measurements behind the label (all from ground-truth state)."""

    offset_xy: float  # [m] cube center to cylinder axis, horizontal, at the end
    max_corner_radius: float  # [m] farthest cube bottom corner from the cylinder axis
    tilt_deg: float  # [deg] angle between cube z-axis and world z (mod cube symmetry)
    lift_height: float  # [m] max rise of the cube above its start while grasped
    cube_height: float  # [m] final cube bottom height above table top
    on_cylinder: bool  # cube bottom within tolerance of the cylinder top, in contact
    contact_pairs: tuple[str, ...]  # unexpected contacts "geomA|geomB" during execution
    max_contact_force: float  # [N] largest normal force of an unexpected contact
    # [deg] largest rotation of the cube in the hand while grasped and lifted (slip, turning)
    hand_rotation_deg: float = 0.0


@dataclass(frozen=True)
class EpisodeResult:
    """Everything one round produced; all predictor inputs exist before the arm moves."""

    seed: int
    target_color: str
    outcome: Outcome
    measurements: OutcomeMeasurements | None  # None for plan_failure before execution
    clean_rgb: np.ndarray  # (H, W, 3) uint8 wrist image at the look pose
    faulty_rgb: np.ndarray  # (H, W, 3) uint8 after image_transform (== clean_rgb if None)
    depth: np.ndarray  # (H, W) float32 clean z-depth [m]
    mask: np.ndarray  # (H, W, 3) uint8: faulty_rgb where the target color's HSV mask is on
    color_masks: dict[str, np.ndarray]  # color -> (H, W) bool HSV mask of faulty_rgb
    detections: dict[str, Detection | None]  # color -> detection, None when missed
    pick_xyz: np.ndarray  # (3,) planned grasp point [m]; NaN when target cube missed
    place_xyz: np.ndarray  # (3,) planned place point [m]; NaN when target cylinder missed
    pick_px: np.ndarray  # (2,) (u, v) of pick_xyz in the wrist image; NaN when missed
    place_px: np.ndarray  # (2,) (u, v) of place_xyz in the wrist image; NaN when missed
    look_qpos: np.ndarray  # (7,) arm joints at the look pose [rad]
    camera_K: np.ndarray  # (3, 3) wrist camera intrinsics [px]
    # (4, 4) world_T_camera at the look pose (OpenCV axes: x right, y down, z forward)
    camera_pose: np.ndarray
    ik_names: tuple[str, ...]  # ("pregrasp", "grasp", "lift", "preplace", "place")
    ik_targets: np.ndarray  # (len(ik_names), 7) IK joint solutions [rad]; NaN rows if unsolved
    waypoints: np.ndarray  # (n, 7) planned arm joint waypoints, whole round [rad]
    waypoint_times: np.ndarray  # (n,) time of each waypoint from motion start [s]
    gripper_commands: np.ndarray  # (n,) 0 open / 1 closed at each waypoint
    # Ground truth of the layout: color -> {"cube": [x, y, yaw], "cylinder": [x, y]} [m, rad]
    true_poses: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    grasp_yaw: float = float("nan")  # [rad] planned finger-closing axis yaw; NaN without plan
    target_blobs: int = 0  # connected blobs (>= perception.min_blob_px) in the target mask
    timings: dict[str, float] = field(default_factory=dict)  # phase -> wall seconds
    info: dict[str, Any] = field(default_factory=dict)  # extra diagnostics (JSON-able)

    @property
    def failure(self) -> bool:
        return self.outcome.failure
