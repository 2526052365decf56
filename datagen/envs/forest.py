"""``f2f/ForestFlight-v0``: the forest quadrotor, one camera frame per step (Gymnasium).

::

    import gymnasium as gym, datagen.envs
    env = gym.make("f2f/ForestFlight-v0", condition="glare", distance=150.0)
    obs, info = env.reset(seed=77)                 # forest, start and noise of seed 77
    obs, reward, terminated, truncated, info = env.step(0)      # fly one frame
    state = env.unwrapped.get_state()              # mj_getState + the flight's Python state
    obs, *_ = env.step(2)                          # a maneuver (sim.forest.constants)
    env.unwrapped.set_state(state)                 # back: the same frames replay bit-exactly

Action 0 flies one frame with the flight's primitive planner; 1-4 fly one of the paper's
recovery maneuvers to its end (``info["maneuver"]`` says whether perception recovered). The
observation is what the vehicle has: the camera frame (illumination and the condition's
camera fault), the depth-from-motion point and track counts, its position, yaw and speed;
the ground-truth perception-failure label is in ``info`` only. Reward: meters flown along
the route, -10 for a crash (terminated), -1 per too-close intervention; truncated at the
route's end or ``max_frames``.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from datagen.envs.forest_core import ACTIONS, FlightCore
from datagen.envs.rounds import sample_seed_of
from f2f.errors import InvalidParameterError
from sim.forest.config import SimConfig


class ForestFlightEnv(gym.Env[dict[str, Any], np.int64]):
    """The forest flight (module docstring).

    Args:
        condition: ``sim.forest.constants.CONDITIONS`` or ``fault:<name>``.
        distance: route length [m].
        max_frames: truncation after this many camera frames.
        config: a whole ``SimConfig`` instead of a named condition.
        render_mode: None or ``"rgb_array"`` (the camera frame).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 16}

    def __init__(self, condition: str = "good", distance: float = 200.0,
                 max_frames: int = 2000, config: SimConfig | None = None,
                 render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise InvalidParameterError(
                f"render_mode={render_mode!r} is not valid; valid: None, 'rgb_array'"
            )
        self.core = FlightCore(condition, distance, max_frames, config)
        self.render_mode = render_mode
        self.observation_space = spaces.Dict({
            k: spaces.Box(lo, hi, shape, dtype)
            for k, (shape, dtype, lo, hi) in self.core.layout().items()
        })
        self.action_space = spaces.Discrete(len(ACTIONS))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, Any], dict[str, Any]]:
        super().reset(seed=seed)
        if options:
            raise InvalidParameterError(
                f"ForestFlight-v0 takes no reset options, got {sorted(options)}; choose the "
                "condition at gym.make(..., condition=...)"
            )
        obs = self.core.reset(sample_seed_of(seed, self.np_random))
        return obs, self.core.info()

    def step(self, action: Any) -> tuple[dict[str, Any], SupportsFloat, bool, bool,
                                         dict[str, Any]]:
        return self.core.step(action)

    def get_state(self) -> dict[str, Any]:
        """The flight's snapshot (``mj_getState`` and its Python state) and this episode's."""
        return self.core.get_state()

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s state; the following steps replay bit-exactly."""
        self.core.set_state(state)

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode != "rgb_array" or self.core.last_image is None:
            return None
        return self.core.last_image.copy()

    def close(self) -> None:
        self.core.close()
