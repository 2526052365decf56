"""Names of every body, site, camera, joint, actuator and geom of the Panda scene.

Code looks IDs up by these names (``model.site(TCP_SITE).id``); no string literals elsewhere.
"""

from __future__ import annotations

from pathlib import Path

import assets

ASSET_DIR = Path(assets.__file__).resolve().parent / "panda"
PANDA_XML = ASSET_DIR / "panda.xml"

COLORS: tuple[str, ...] = ("red", "green", "blue", "yellow")

ARM_JOINTS: tuple[str, ...] = tuple(f"joint{i}" for i in range(1, 8))
FINGER_JOINTS: tuple[str, ...] = ("finger_joint1", "finger_joint2")
ARM_ACTUATORS: tuple[str, ...] = tuple(f"actuator{i}" for i in range(1, 8))
FINGER_ACTUATORS: tuple[str, ...] = ("finger_actuator1", "finger_actuator2")

ROBOT_ROOT_BODY = "link0"
LINK_BODIES: tuple[str, ...] = tuple(f"link{i}" for i in range(8))
HAND_BODY = "hand"
FINGER_BODIES: tuple[str, ...] = ("left_finger", "right_finger")
FINGER_PAD_GEOMS: tuple[str, ...] = ("left_finger_pad", "right_finger_pad")
TCP_SITE = "tcp"

# The IK targets of one round, in the order of EpisodeResult.ik_targets's rows (and of the
# dataset's ik_targets column).
IK_NAMES: tuple[str, ...] = ("pregrasp", "grasp", "lift", "preplace", "place")

WRIST_CAMERA = "wrist"
OVERVIEW_CAMERA = "overview"

TABLE_BODY = "table"
TABLE_GEOM = "table_top"  # the collision plane at the table top
TABLE_BODY_GEOM = "table_body"  # visual box under it
FLOOR_GEOM = "floor"

# Planning-model additions (robot-only model plus mocap obstacle proxies).
HELD_CUBE_BODY = "held_cube"
HELD_CUBE_GEOM = "held_cube_geom"


def cube_body(color: str) -> str:
    """Body name of the free-jointed cube of ``color``."""
    return f"cube_{color}"


def cube_geom(color: str) -> str:
    return f"cube_{color}_geom"


def cube_joint(color: str) -> str:
    return f"cube_{color}_free"


def cylinder_body(color: str) -> str:
    """Body name of the (static, mocap) cylinder of ``color``."""
    return f"cylinder_{color}"


def cylinder_geom(color: str) -> str:
    return f"cylinder_{color}_geom"
