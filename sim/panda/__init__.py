"""The Panda color-match simulator (paper 1): scene, wrist camera, HSV perception, mink IK,
OMPL planning, scripted execution and ground-truth outcome labels.

    from sim.panda import PandaConfig, PandaSim, run_episode
    result = run_episode(PandaConfig(), seed=0)   # or PandaSim(cfg).run(seed, image_transform)
"""

import os as _os

from sim.errors import RenderBackendError as _RenderBackendError
from sim.gl import select_gl_backend as _select_gl_backend

try:  # mujoco opens the GL library named by MUJOCO_GL at import time
    import mujoco as _mujoco  # noqa: F401
except (ImportError, AttributeError, OSError) as _e:
    _select_gl_backend(_os.environ)  # raises RenderBackendError naming the fix
    raise _RenderBackendError(
        f"importing mujoco failed with MUJOCO_GL={_os.environ.get('MUJOCO_GL', '')!r}: {_e}. "
        "Set MUJOCO_GL=egl (Mesa EGL: apt-get install libegl1 libgl1-mesa-dri) or install "
        "the library of the backend you named (OSMesa: apt-get install libosmesa6)."
    ) from _e

from sim.panda.config import (  # noqa: E402
    CameraConfig,
    ExecutorConfig,
    LabelConfig,
    PandaConfig,
    PerceptionConfig,
    PlannerConfig,
    SceneConfig,
)
from sim.panda.episode import (  # noqa: E402
    PandaSim,
    detections_equal,
    offset_detection,
    run_episode,
)
from sim.panda.kinematics import tcp_position  # noqa: E402
from sim.panda.types import (  # noqa: E402
    OUTCOME_NAMES,
    Detection,
    EpisodeResult,
    Outcome,
    OutcomeMeasurements,
)

__all__ = [
    "OUTCOME_NAMES",
    "CameraConfig",
    "Detection",
    "EpisodeResult",
    "ExecutorConfig",
    "LabelConfig",
    "Outcome",
    "OutcomeMeasurements",
    "PandaConfig",
    "PandaSim",
    "PerceptionConfig",
    "PlannerConfig",
    "SceneConfig",
    "detections_equal",
    "offset_detection",
    "run_episode",
    "tcp_position",
]
