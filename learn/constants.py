"""Names shared by the learning code: dataset columns, input keys, image sizes.

Column names come from :mod:`datagen.layout` (the one declaration of the dataset layout);
no module in ``learn/`` spells them as literals.
"""

from __future__ import annotations

from typing import Final

from datagen import layout as L

# Dataset group and columns: declared once in datagen.layout (docs/dataset.md), named here
# as the learning code reads them.
SAMPLES_GROUP: Final = L.SAMPLES
COL_FAULTY_RGB: Final = L.FAULTY_RGB  # (N,480,640,3) uint8
COL_CLEAN_RGB: Final = L.CLEAN_RGB  # (N,480,640,3) uint8
COL_MASK: Final = L.MASK  # (N,480,640,3) uint8
COL_WAYPOINTS: Final = L.WAYPOINTS  # (N,Wmax,7) float32 [rad]
COL_WAYPOINTS_LEN: Final = L.WAYPOINTS_LEN  # (N,) int32
COL_IK_TARGETS: Final = L.IK_TARGETS  # (N,5,7) float32 [rad], attribute `names`
COL_CAMERA_K: Final = L.CAMERA_K  # (N,3,3) float32 [px]
COL_CAMERA_POSE: Final = L.CAMERA_POSE  # (N,4,4) float32 world_T_camera, OpenCV axes
COL_PICK_XYZ: Final = L.PICK_XYZ  # (N,3) float32 [m]
COL_PLACE_XYZ: Final = L.PLACE_XYZ  # (N,3) float32 [m]
COL_FAULT_TYPE: Final = L.FAULT_TYPE  # (N,) str
COL_FAILURE: Final = L.FAILURE  # (N,) bool
COL_OUTCOME: Final = L.OUTCOME  # (N,) int8, attribute `names` (code -> name); optional here
COL_FAILURE_CLEAN: Final = L.FAILURE_CLEAN  # (N,) bool, the clean image's; optional here
ATTR_NAMES: Final = L.ATTR_NAMES

IK_GRASP: Final = "grasp"  # row of ik_targets used as the pick action point
IK_PLACE: Final = "place"  # row of ik_targets used as the place action point
FAULT_NONE: Final = L.NO_FAULT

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
