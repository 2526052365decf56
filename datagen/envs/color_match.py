"""Gymnasium environments of the color-match game (``pip install 'f2f[gym]'``).

``f2f/ColorMatchDecision-v0``: one decision per round (the paper's Fig. 5). ``reset`` renders
the wrist image, applies the sample's fault, detects and plans; the observation is what a
failure predictor sees before the arm moves (faulty image, masked image, pick and place
point images, the plan). Action 0 proceeds (the round is executed; reward +1 success, -1
failure, from the simulator's ground truth), 1 terminates (reward 0). One step ends it.

``f2f/ColorMatchMonitor-v0``: one step per segment of the plan (approach, grasp, lift,
transfer, place, release, retreat, settle). The observation is the wrist camera (through the
fault, a fresh draw per frame), the arm's joint positions and the finger opening; action 0
continues to the end of the next segment, 1 aborts (reward 0). Reaching the end gives +1 /
-1 by the ground-truth outcome.

::

    import gymnasium as gym, datagen.envs
    env = gym.make("f2f/ColorMatchDecision-v0", preset="blur")
    obs, info = env.reset(seed=123)                       # the dataset row whose seed is 123
    obs, info = env.reset(seed=123, options={"fault": "blur", "params": {"k": 64}})
    obs, info = env.reset(seed=123, options={"severity": 5})
    obs, r, terminated, truncated, info = env.step(0)     # proceed

``reset(seed=s)`` with the dataset's ``--preset`` (and ``--profile`` / ``--set``, or
``config=`` a file's stored config) reproduces the dataset row whose ``seed`` column is ``s``:
the same fault draw, the same faulty image bytes, the same outcome. Missing detections are
flagged (``pick_valid`` 0, point image black, pixel 0), never NaN.
"""

from __future__ import annotations

import copy
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from datagen.envs.monitor import RoundMonitor
from datagen.envs.rounds import (
    DEFAULT_REWARD,
    JOINT_LIMIT,
    DecisionReward,
    Scene,
    fault_for,
    fault_info,
    finite_or_zero,
    point_image,
    sample_seed_of,
    transform_of,
)
from f2f.errors import InvalidParameterError
from sim.panda.config import DEFAULT_PROFILE
from sim.panda.episode import PandaSim, Round
from sim.panda.types import OUTCOME_NAMES, EpisodeResult

PX_LIMIT = 1e4  # [px] bound of the pixel observations (detections lie in the image)


def _scene(preset: str, profile: str, overrides: tuple[str, ...], config: Any) -> Scene:
    if config is not None:
        return Scene.of_dataset(config)
    return Scene.of(preset, profile, tuple(overrides))


class ColorMatchDecisionEnv(gym.Env[dict[str, Any], np.int64]):
    """One proceed / terminate decision per color-match round (see the module docstring).

    Args:
        preset: the fault preset of ``f2f generate`` (``f2f generate --list-presets``).
        profile, overrides: the scene profile and ``--set`` overrides, as for generate.
        config: a dataset file's ``config`` attribute (JSON): that file's scene and preset.
        reward: the rewards (default +1 / -1 / 0).
        max_waypoints: rows of the ``waypoints`` observation (zero padded).
        render_mode: None or ``"rgb_array"`` (the faulty wrist image).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}
    PROCEED = 0
    TERMINATE = 1

    def __init__(self, preset: str = "combination", profile: str = DEFAULT_PROFILE,
                 overrides: tuple[str, ...] = (), config: str | bytes | None = None,
                 reward: DecisionReward = DEFAULT_REWARD, max_waypoints: int = 256,
                 render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise InvalidParameterError(
                f"render_mode={render_mode!r} is not valid; valid: None, 'rgb_array'"
            )
        self.scene = _scene(preset, profile, overrides, config)
        self.sim = PandaSim(self.scene.panda)
        self.render_mode = render_mode
        self._reward = reward
        self._wmax = int(max_waypoints)
        cam = self.scene.panda.camera
        h, w = int(cam.height), int(cam.width)
        img = spaces.Box(0, 255, (h, w, 3), np.uint8)
        dots = spaces.Box(0, 255, (h, w), np.uint8)
        px = spaces.Box(-PX_LIMIT, PX_LIMIT, (2,), np.float32)
        self.observation_space = spaces.Dict({
            "faulty_rgb": img,
            "mask": img,
            "pick_image": dots,
            "place_image": dots,
            "pick_px": px,
            "place_px": px,
            "pick_valid": spaces.Discrete(2),
            "place_valid": spaces.Discrete(2),
            "waypoints": spaces.Box(-JOINT_LIMIT, JOINT_LIMIT, (self._wmax, 7), np.float32),
            "waypoints_len": spaces.Discrete(self._wmax + 1),
            "gripper_commands": spaces.MultiBinary(self._wmax),
            "ik_targets": spaces.Box(-JOINT_LIMIT, JOINT_LIMIT, (5, 7), np.float32),
            "ik_valid": spaces.MultiBinary(5),
        })
        self.action_space = spaces.Discrete(2)
        self.last_result: EpisodeResult | None = None
        self._pending = False
        self._seed = 0
        self._fault: dict[str, Any] = {}

    def _obs(self, r: EpisodeResult) -> dict[str, Any]:
        n = min(len(r.waypoints), self._wmax)
        if len(r.waypoints) > self._wmax:
            raise InvalidParameterError(
                f"the round planned {len(r.waypoints)} waypoints, more than max_waypoints="
                f"{self._wmax}; pass a larger max_waypoints"
            )
        wp = np.zeros((self._wmax, 7), np.float32)
        wp[:n] = r.waypoints[:n]
        grip = np.zeros(self._wmax, np.int8)
        grip[:n] = r.gripper_commands[:n]
        h, w = r.faulty_rgb.shape[:2]
        pick, pick_ok = finite_or_zero(r.pick_px)
        place, place_ok = finite_or_zero(r.place_px)
        ik, ik_ok = finite_or_zero(r.ik_targets)
        return {
            "faulty_rgb": r.faulty_rgb.copy(),
            "mask": r.mask.copy(),
            "pick_image": point_image(r.pick_px, h, w),
            "place_image": point_image(r.place_px, h, w),
            "pick_px": np.clip(pick, -PX_LIMIT, PX_LIMIT),
            "place_px": np.clip(place, -PX_LIMIT, PX_LIMIT),
            "pick_valid": int(pick_ok[0]),
            "place_valid": int(place_ok[0]),
            "waypoints": np.clip(wp, -JOINT_LIMIT, JOINT_LIMIT),
            "waypoints_len": n,
            "gripper_commands": grip,
            "ik_targets": np.clip(ik, -JOINT_LIMIT, JOINT_LIMIT),
            "ik_valid": ik_ok,
        }

    def _info(self, r: EpisodeResult) -> dict[str, Any]:
        return {"seed": self._seed, "fault": copy.deepcopy(self._fault),
                "target_color": r.target_color}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, Any], dict[str, Any]]:
        super().reset(seed=seed)
        self._seed = sample_seed_of(seed, self.np_random)
        draw = fault_for(self.scene.preset, self._seed, options)
        self._fault = fault_info(draw)
        self.last_result = self.sim.run(self._seed, transform_of(draw))
        self._pending = True
        return self._obs(self.last_result), self._info(self.last_result)

    def step(self, action: Any) -> tuple[dict[str, Any], SupportsFloat, bool, bool,
                                         dict[str, Any]]:
        if not self._pending or self.last_result is None:
            raise InvalidParameterError("the round is over: call reset() before step()")
        r = self.last_result
        reward = self._reward.of(action, r.failure)
        self._pending = False
        a = int(np.asarray(action))
        info = self._info(r) | {"outcome": r.outcome.value, "failure": r.failure,
                                "proceeded": a == self.PROCEED}
        return self._obs(r), float(reward), True, False, info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode != "rgb_array" or self.last_result is None:
            return None
        return self.last_result.faulty_rgb.copy()

    def close(self) -> None:
        self.sim.cameras.close()

    @staticmethod
    def outcome_names() -> tuple[str, ...]:
        return OUTCOME_NAMES


class ColorMatchMonitorEnv(gym.Env[dict[str, Any], np.int64]):
    """Continue / abort at every plan segment of a color-match round (module docstring).

    The wrist camera's frame after segment ``k`` goes through the sample's fault with the
    generator ``default_rng([seed, 1, k])`` (``k = 0``: the look image, ``[seed, 1]`` as in
    the dataset). The ground-truth outcome is simulated at reset (the same round executed to
    its end), so an abort is scored against what would have happened (``info["outcome"]``);
    a round continued to the end ends in exactly that outcome (tested).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}
    CONTINUE = RoundMonitor.CONTINUE
    ABORT = RoundMonitor.ABORT

    def __init__(self, preset: str = "combination", profile: str = DEFAULT_PROFILE,
                 overrides: tuple[str, ...] = (), config: str | bytes | None = None,
                 reward: DecisionReward = DEFAULT_REWARD, render_mode: str | None = None
                 ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise InvalidParameterError(
                f"render_mode={render_mode!r} is not valid; valid: None, 'rgb_array'"
            )
        self.core = RoundMonitor(_scene(preset, profile, overrides, config), reward)
        self.render_mode = render_mode
        self.observation_space = spaces.Dict({
            k: (spaces.Discrete(int(hi) + 1) if k == "segment"
                else spaces.Box(lo, hi, shape, dtype))
            for k, (shape, dtype, lo, hi) in self.core.layout().items()
        })
        self.action_space = spaces.Discrete(2)

    @property
    def truth(self) -> EpisodeResult | None:
        return self.core.truth

    @property
    def round(self) -> Round | None:
        return self.core.round

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, Any], dict[str, Any]]:
        super().reset(seed=seed)
        obs = self.core.reset(sample_seed_of(seed, self.np_random), options)
        return obs, self.core.info()

    def step(self, action: Any) -> tuple[dict[str, Any], SupportsFloat, bool, bool,
                                         dict[str, Any]]:
        obs, reward, done, info = self.core.step(action)
        return obs, reward, done, False, info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode != "rgb_array" or self.core.frame is None:
            return None
        return self.core.frame.copy()

    def close(self) -> None:
        self.core.close()
