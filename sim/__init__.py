"""f2f simulators: the Panda color-match scene and the forest quadrotor.

Importing ``sim`` does nothing but define the package: the headless GL backend is chosen
where MuJoCo is first imported by a simulator module (:mod:`sim._mujoco`), because MuJoCo
binds its GL backend at import time. ``sim`` imports nothing of the layers above it.
"""

from sim.errors import (
    F2FError,
    InvalidNameError,
    InvalidParameterError,
    PlanningError,
    PlanningTimeoutError,
    RenderBackendError,
)

__all__ = [
    "F2FError",
    "InvalidNameError",
    "InvalidParameterError",
    "PlanningError",
    "PlanningTimeoutError",
    "RenderBackendError",
]
