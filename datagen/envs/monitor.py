"""A color-match round executed one plan segment at a time, with continue / abort decisions.

The core of ``f2f/ColorMatchMonitor-v0`` (Gymnasium) and ``load("panda", "monitor")``
(dm_control): no environment API here, only the round, its observations and rewards.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from datagen.envs.rounds import (
    DEFAULT_REWARD,
    JOINT_LIMIT,
    DecisionReward,
    Scene,
    fault_for,
    fault_info,
    transform_of,
)
from f2f.errors import InvalidParameterError
from sim.panda.episode import PandaSim, Round
from sim.panda.types import EpisodeResult

MAX_SEGMENTS = 16  # plan segments of a round with the settle (rounds plan 8)


class RoundMonitor:
    """Reset to a sample seed, then continue (0) or abort (1) after every plan segment.

    The wrist frame after segment ``k`` goes through the sample's fault with
    ``default_rng([seed, 1, k])`` (``k = 0`` is the look image, stream ``[seed, 1]`` as in the
    dataset). The round's ground-truth outcome is simulated at reset.
    """

    CONTINUE = 0
    ABORT = 1

    def __init__(self, scene: Scene, reward: DecisionReward = DEFAULT_REWARD) -> None:
        self.scene = scene
        self.sim = PandaSim(scene.panda)
        self.reward = reward
        self.truth: EpisodeResult | None = None
        self.round: Round | None = None
        self.frame: np.ndarray | None = None
        self.seed = 0
        self.fault: dict[str, Any] = {}
        self.segment = 0
        self.over = True
        self._transform: Any = None

    def layout(self) -> dict[str, tuple[tuple[int, ...], Any, float, float]]:
        """Observation name -> (shape, dtype, low, high)."""
        cam, ec = self.scene.panda.camera, self.scene.panda.executor
        grip_hi = float(max(ec.gripper_open, ec.gripper_closed)) + 0.01
        return {
            "wrist_rgb": ((int(cam.height), int(cam.width), 3), np.uint8, 0, 255),
            "qpos": ((7,), np.float32, -JOINT_LIMIT, JOINT_LIMIT),
            "gripper": ((1,), np.float32, 0.0, grip_hi),
            "segment": ((), np.int64, 0, MAX_SEGMENTS),
        }

    def reset(self, seed: int, options: dict[str, Any] | None = None) -> dict[str, Any]:
        self.seed = int(seed)
        draw = fault_for(self.scene.preset, self.seed, options)
        self.fault = fault_info(draw)
        self._transform = transform_of(draw)
        self.truth = self.sim.run(self.seed, self._transform)
        self.round = self.sim.begin(self.seed, self._transform)
        self.segment = 0
        self.over = False
        return self.observe()

    def observe(self) -> dict[str, Any]:
        if self.round is None:
            raise InvalidParameterError("call reset() first")
        sim, d = self.sim, self.sim.data
        if self.segment == 0:
            frame = self.round.partial.faulty_rgb
        else:
            frame = sim.cameras.wrist_rgb(d)
            if self._transform is not None:
                frame = self._transform(frame, np.random.default_rng([self.seed, 1,
                                                                      self.segment]))
        self.frame = frame
        hi = self.layout()["gripper"][3]
        fingers = float(np.mean(d.qpos[sim.finger_qadr]))
        return {
            "wrist_rgb": frame.copy(),
            "qpos": np.clip(d.qpos[sim.arm_qadr], -JOINT_LIMIT, JOINT_LIMIT).astype(np.float32),
            "gripper": np.array([min(max(fingers, 0.0), hi)], np.float32),
            "segment": min(self.segment, MAX_SEGMENTS),
        }

    def info(self) -> dict[str, Any]:
        if self.round is None or self.truth is None:
            return {}
        return {"seed": self.seed, "fault": copy.deepcopy(self.fault),
                "segments": len(self.round.segment_ticks),
                "target_color": self.round.partial.target_color,
                "outcome": self.truth.outcome.value, "failure": self.truth.failure}

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, dict[str, Any]]:
        """(observation, reward, done, info) after continuing or aborting."""
        if self.over or self.round is None or self.truth is None:
            raise InvalidParameterError("the round is over: call reset() before step()")
        a = int(np.asarray(action))
        if a not in (self.CONTINUE, self.ABORT):
            raise InvalidParameterError(f"action must be 0 (continue) or 1 (abort), got {a}")
        rnd = self.round
        if a == self.ABORT:
            self.over = True
            return self.observe(), float(self.reward.terminate), True, \
                self.info() | {"aborted": True}
        ticks = rnd.segment_ticks
        if self.segment < len(ticks):
            rnd.advance_to(ticks[self.segment])
        self.segment += 1
        obs = self.observe()
        if not rnd.done or self.segment < len(ticks):
            return obs, 0.0, False, self.info()
        self.over = True
        result = rnd.result()
        reward = self.reward.failure if result.failure else self.reward.success
        return obs, float(reward), True, self.info() | {"aborted": False,
                                                         "result_outcome": result.outcome.value}

    def close(self) -> None:
        self.sim.cameras.close()
