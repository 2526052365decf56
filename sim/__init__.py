"""f2f simulators: the Panda color-match scene and the forest quadrotor.

Importing ``sim`` selects a headless GL backend for MuJoCo (see :mod:`sim.gl`) before
``mujoco`` is imported, so import ``sim`` (or any f2f module) before ``mujoco``.
"""

from sim import gl as _gl

_gl.configure()

from sim.errors import (  # noqa: E402
    CheckpointError,
    DatasetError,
    F2FError,
    InvalidNameError,
    InvalidParameterError,
    PlanningError,
    RenderBackendError,
)

__all__ = [
    "CheckpointError",
    "DatasetError",
    "F2FError",
    "InvalidNameError",
    "InvalidParameterError",
    "PlanningError",
    "RenderBackendError",
]
