"""The Panda color-match simulator (paper 1): scene, wrist camera, HSV perception, mink IK,
OMPL planning, scripted execution and ground-truth outcome labels.

    from sim.panda import PandaConfig, PandaSim, run_episode
    result = run_episode(None, seed=0)   # the default pipeline (profile "paper")
    # or PandaSim(cfg).run(seed, image_transform); PandaConfig() alone is the base ("calibrated")

The names below are loaded on first use (PEP 562), so importing a light module of this
package (``sim.panda.constants``, ``sim.panda.types``, ``sim.panda.config``) loads neither
mujoco nor mink nor OMPL.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sim.panda.config import (
        CameraConfig,
        ExecutorConfig,
        LabelConfig,
        PandaConfig,
        PerceptionConfig,
        PlannerConfig,
        SceneConfig,
    )
    from sim.panda.episode import PandaSim, detections_equal, offset_detection, run_episode
    from sim.panda.kinematics import tcp_position
    from sim.panda.types import (
        OUTCOME_NAMES,
        Detection,
        EpisodeResult,
        Outcome,
        OutcomeMeasurements,
    )

_WHERE: dict[str, str] = {
    **dict.fromkeys(("CameraConfig", "ExecutorConfig", "LabelConfig", "PandaConfig",
                     "PerceptionConfig", "PlannerConfig", "SceneConfig"), "sim.panda.config"),
    **dict.fromkeys(("PandaSim", "detections_equal", "offset_detection", "run_episode"),
                    "sim.panda.episode"),
    "tcp_position": "sim.panda.kinematics",
    **dict.fromkeys(("OUTCOME_NAMES", "Detection", "EpisodeResult", "Outcome",
                     "OutcomeMeasurements"), "sim.panda.types"),
}

__all__ = [
    "CameraConfig",
    "Detection",
    "EpisodeResult",
    "ExecutorConfig",
    "LabelConfig",
    "OUTCOME_NAMES",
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


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'sim.panda' has no attribute {name!r}")
    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value
    return value
