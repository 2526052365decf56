"""Names shared by the learning code: dataset columns, input keys, image sizes.

Column names follow ``docs/dataset.md``; no other module in ``learn/`` spells them as literals.
"""

from __future__ import annotations

from typing import Final

# Dataset group and columns (docs/dataset.md).
SAMPLES_GROUP: Final = "samples"
COL_FAULTY_RGB: Final = "faulty_rgb"  # (N,480,640,3) uint8
COL_CLEAN_RGB: Final = "clean_rgb"  # (N,480,640,3) uint8
COL_MASK: Final = "mask"  # (N,480,640,3) uint8
COL_WAYPOINTS: Final = "waypoints"  # (N,Wmax,7) float32 [rad]
COL_WAYPOINTS_LEN: Final = "waypoints_len"  # (N,) int32
COL_IK_TARGETS: Final = "ik_targets"  # (N,5,7) float32 [rad], attribute `names`
COL_CAMERA_K: Final = "camera_K"  # (N,3,3) float32 [px]
COL_CAMERA_POSE: Final = "camera_pose"  # (N,4,4) float32 world_T_camera, OpenCV axes
COL_PICK_XYZ: Final = "pick_xyz"  # (N,3) float32 [m]
COL_PLACE_XYZ: Final = "place_xyz"  # (N,3) float32 [m]
COL_FAULT_TYPE: Final = "fault_type"  # (N,) str
COL_FAILURE: Final = "failure"  # (N,) bool
COL_OUTCOME: Final = "outcome"  # (N,) int8, attribute `names` (code -> name); optional here
COL_FAILURE_CLEAN: Final = "failure_clean"  # (N,) bool, same seed with the clean image; optional
ATTR_NAMES: Final = "names"

IK_GRASP: Final = "grasp"  # row of ik_targets used as the pick action point
IK_PLACE: Final = "place"  # row of ik_targets used as the place action point
FAULT_NONE: Final = "none"

# The wrist camera's raw image size (docs/dataset.md) and the predictors' input size (NOTES).
RAW_HEIGHT: Final = 480
RAW_WIDTH: Final = 640
INPUT_HEIGHT: Final = 240
INPUT_WIDTH: Final = 320
DOT_SIZE_RAW: Final = 10  # side of a Waypoints2Img square in raw-image pixels (paper III-B)

# Keys of one model input batch (see learn.models.base.Inputs).
KEY_RGB: Final = "rgb"  # (B,3,H,W) float32 in [0,1], the faulty image
KEY_MASK: Final = "mask"  # (B,3,H,W) float32 in [0,1], the masked image
KEY_PICK: Final = "pick"  # (B,1,H,W) float32 {0,1}, pick dot image
KEY_PLACE: Final = "place"  # (B,1,H,W) float32 {0,1}, place dot image
KEY_WAYPOINTS: Final = "waypoints"  # (B,K,7) float32 [rad], resampled planned path
KEY_CLEAN: Final = "clean"  # (B,3,H,W) float32 in [0,1], the clean frame (AEAD)
KEY_LABEL: Final = "label"  # (B,) float32, 1 = failure
KEY_FAULTY: Final = "is_faulty"  # (B,) float32, 1 = a fault was applied
KEY_INDEX: Final = "index"  # (B,) int64, row in the file
