"""The Panda color-match simulator (paper 1): scene, wrist camera, HSV perception, mink IK,
OMPL planning, scripted execution and ground-truth outcome labels.

    from sim.panda import PandaConfig, PandaSim, run_episode
    result = run_episode(PandaConfig(), seed=0)   # or PandaSim(cfg).run(seed, image_transform)
"""

from sim.panda.config import (
    CameraConfig,
    ExecutorConfig,
    LabelConfig,
    PandaConfig,
    PerceptionConfig,
    PlannerConfig,
    SceneConfig,
)
from sim.panda.episode import (
    PandaSim,
    detections_equal,
    offset_detection,
    run_episode,
)
from sim.panda.kinematics import tcp_position
from sim.panda.types import (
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
