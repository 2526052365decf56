"""A ``dm_env`` interface to the color-match game: the paper's Fig. 5 decision.

Each episode is one round. :meth:`ColorMatchEnv.reset` renders the wrist image at the look
pose, passes it through the caller's camera fault, detects and plans; the first observation
holds every predictor input that exists before the arm moves (faulty image, masked image,
pick/place pixels, planned waypoints). The agent answers with one action, ``PROCEED`` or
``TERMINATE``; the episode then ends with a reward from the simulator's ground-truth
outcome. ``env.last_result`` is the full :class:`~sim.panda.types.EpisodeResult`.

Faults live downstream of ``sim`` (in ``faults``), so the environment takes a function
``fault_for_seed(seed) -> image_transform | None`` rather than fault names::

    import faults
    from sim.panda.env import ColorMatchEnv
    env = ColorMatchEnv(fault_for_seed=lambda s: faults.make_transform("blur", k=65))
    ts = env.reset()
    ts = env.step(ColorMatchEnv.PROCEED)     # ts.reward: +1 success, -1 failure

The round is executed at reset time (its outcome is hidden until the step), so a
``TERMINATE`` still tells, through ``last_result``, what proceeding would have done.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import dm_env
import numpy as np
from dm_env import specs

from sim.errors import InvalidParameterError
from sim.panda.config import PandaConfig
from sim.panda.episode import ImageTransform, PandaSim
from sim.panda.types import OUTCOME_NAMES, EpisodeResult


@dataclass(frozen=True)
class DecisionReward:
    """Rewards of one round, from the simulator's ground-truth outcome."""

    success: float = 1.0  # reward for proceeding when the round succeeds
    failure: float = -1.0  # reward for proceeding when the round fails
    terminate: float = 0.0  # reward for stopping (whatever would have happened)

    def of(self, action: Any, failure: bool) -> float:
        """Reward of ``action`` (0 proceed, 1 terminate) on a round whose simulated outcome
        is ``failure``; any other action is an InvalidParameterError."""
        a = int(np.asarray(action))
        if a not in (0, 1):
            raise InvalidParameterError(f"action must be 0 (PROCEED) or 1 (TERMINATE), got {a}")
        if a == 1:
            return self.terminate
        return self.failure if failure else self.success


class ColorMatchEnv(dm_env.Environment):
    """One-step decision environment over :class:`~sim.panda.episode.PandaSim` rounds."""

    PROCEED = 0
    TERMINATE = 1

    def __init__(
        self,
        config: PandaConfig | None = None,
        fault_for_seed: Callable[[int], ImageTransform | None] | None = None,
        seeds: Iterable[int] | None = None,
        reward: DecisionReward = DecisionReward(),
        max_waypoints: int = 256,
    ) -> None:
        self.sim = PandaSim(config)
        self._fault_for_seed = fault_for_seed
        self._seeds: Iterator[int] = iter(seeds) if seeds is not None else itertools.count()
        self._reward = reward
        self._wmax = int(max_waypoints)
        self.last_result: EpisodeResult | None = None
        self._pending = False

    def _observation(self, r: EpisodeResult) -> dict[str, np.ndarray]:
        n = min(len(r.waypoints), self._wmax)
        wp = np.zeros((self._wmax, 7), np.float32)
        wp[:n] = r.waypoints[:n]
        return {
            "faulty_rgb": r.faulty_rgb,
            "mask": r.mask,
            "pick_px": r.pick_px.astype(np.float32),
            "place_px": r.place_px.astype(np.float32),
            "waypoints": wp,
            "waypoints_len": np.int32(n),
            "ik_targets": np.nan_to_num(r.ik_targets).astype(np.float32),
        }

    def reset(self) -> dm_env.TimeStep:
        try:
            seed = int(next(self._seeds))
        except StopIteration:
            raise InvalidParameterError(
                "ColorMatchEnv ran out of seeds; pass a longer `seeds` iterable (or none)"
            ) from None
        transform = self._fault_for_seed(seed) if self._fault_for_seed else None
        self.last_result = self.sim.run(seed, transform)
        self._pending = True
        return dm_env.restart(self._observation(self.last_result))

    def step(self, action: Any) -> dm_env.TimeStep:
        if not self._pending or self.last_result is None:
            return self.reset()
        r = self.last_result
        reward = self._reward.of(action, r.failure)
        self._pending = False
        return dm_env.termination(np.float32(reward), self._observation(r))

    def observation_spec(self) -> dict[str, specs.Array]:
        cam = self.sim.config.camera
        img = (cam.height, cam.width, 3)
        return {
            "faulty_rgb": specs.BoundedArray(img, np.uint8, 0, 255, "faulty_rgb"),
            "mask": specs.BoundedArray(img, np.uint8, 0, 255, "mask"),
            "pick_px": specs.Array((2,), np.float32, "pick_px"),
            "place_px": specs.Array((2,), np.float32, "place_px"),
            "waypoints": specs.Array((self._wmax, 7), np.float32, "waypoints"),
            "waypoints_len": specs.Array((), np.int32, "waypoints_len"),
            "ik_targets": specs.Array((5, 7), np.float32, "ik_targets"),
        }

    def action_spec(self) -> specs.DiscreteArray:
        return specs.DiscreteArray(2, name="proceed_or_terminate")

    def reward_spec(self) -> specs.Array:
        return specs.Array((), np.float32, "reward")

    @staticmethod
    def outcome_names() -> tuple[str, ...]:
        return OUTCOME_NAMES
