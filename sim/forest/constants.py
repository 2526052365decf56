"""Names used by the forest quadrotor simulator: bodies, sites, cameras, actuators, groups.

Look model elements up by these names (``model.camera(CAMERA).id``), never by hard-coded ids.
"""

from __future__ import annotations

from typing import Final, Literal

QUAD_XML: Final = ("forest", "quadrotor.xml")  # assets.path(*QUAD_XML)

QUAD_BODY: Final = "quad"
QUAD_JOINT: Final = "quad_root"
CAMERA: Final = "fpv"
CAMERA_RIGHT: Final = "fpv_right"  # the stereo variant's right camera
IMU_SITE: Final = "imu"
ROTOR_SITES: Final = ("rotor_1", "rotor_2", "rotor_3", "rotor_4")
MOTORS: Final = ("motor_1", "motor_2", "motor_3", "motor_4")
GYRO: Final = "gyro"

FLOOR: Final = "floor"
SUN: Final = "sun"
TREE_PREFIX: Final = "tree"  # tree{i}_trunk, tree{i}_canopy, tree{i}_branch{j}
BUSH_PREFIX: Final = "bush"  # bush{i}

# Geom groups: 0 floor, 1 quadrotor, 2 forest geoms drawn, 5 forest geoms culled (too far).
GROUP_FLOOR: Final = 0
GROUP_QUAD: Final = 1
GROUP_FOREST: Final = 2
GROUP_CULLED: Final = 5

GRAVITY: Final = 9.81  # [m/s^2]

Maneuver = Literal["translate_right", "translate_left", "rotate_right", "rotate_left"]
MANEUVERS: Final[tuple[Maneuver, ...]] = (
    "translate_right",
    "translate_left",
    "rotate_right",
    "rotate_left",
)

# The planner's depth sources (planner.depth_source; docs/forest.md, "Depth variants").
DepthSource = Literal["semidense", "stereo", "true", "sparse"]
DEPTH_SOURCES: Final[tuple[DepthSource, ...]] = ("semidense", "stereo", "true", "sparse")

# Illumination / scene conditions whose failure rate docs/forest.md reports. Camera-fault
# conditions are named "fault:<family>" and come from faults.names().
CONDITIONS: Final = (
    "good",
    "gain",
    "glare",
    "low_light",
    "dark_shadows",
    "textureless",
    "fast_yaw",
)
