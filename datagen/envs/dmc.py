"""The two multi-step environments as ``dm_control.rl.control.Environment`` (``f2f[dmc]``).

Suite-style::

    from datagen.envs import dmc
    env = dmc.load("panda", "monitor", task_kwargs={"preset": "blur", "random": 0})
    env = dmc.load("forest", "flight", task_kwargs={"condition": "glare", "random": 77})
    ts = env.reset()
    while not ts.last():
        ts = env.step(np.int64(0))
    dmc.ALL_TASKS                                   # (("panda", "monitor"), ("forest", "flight"))

Over the same physics as the Gymnasium environments: a :class:`control.Physics` holds the
simulator (its ``MjModel``/``MjData``) and one control step of the Environment is one plan
segment (panda) or one camera frame / maneuver (forest); the Task turns the action into
that step, reads observations and rewards, and ends the episode (discount 0) on an abort,
the round's end or a crash, or (discount 1) at the route's end. ``task_kwargs["random"]``
seeds the episode seeds (an int or a ``np.random.Generator``), as the suite's ``random``.
"""

from __future__ import annotations

import collections
import contextlib
from collections.abc import Iterator
from typing import Any

import numpy as np
from dm_control.rl import control
from dm_env import specs

from datagen.envs.forest_core import ACTIONS, FlightCore
from datagen.envs.monitor import RoundMonitor
from datagen.envs.rounds import DEFAULT_REWARD, SEED_HIGH, DecisionReward, Scene
from f2f.errors import InvalidNameError

ALL_TASKS: tuple[tuple[str, str], ...] = (("panda", "monitor"), ("forest", "flight"))


def _spec(name: str, shape: tuple[int, ...], dtype: Any, lo: float, hi: float
          ) -> specs.BoundedArray:
    return specs.BoundedArray(shape, dtype, lo, hi, name)


class _CorePhysics(control.Physics):
    """A ``control.Physics`` whose ``step`` is one decision step of a core (segment/frame)."""

    def __init__(self, core: Any, model: Any) -> None:
        self.core = core
        self.model = model
        self.action: int = 0
        self.last: tuple[dict[str, Any], float, bool, bool, dict[str, Any]] | None = None
        self.obs: dict[str, Any] = {}

    def data(self) -> Any:
        raise NotImplementedError

    def step(self, n_sub_steps: int = 1) -> None:
        for _ in range(max(1, int(n_sub_steps))):
            if self.last is not None and (self.last[2] or self.last[3]):
                return
            out = self.core.step(self.action)
            if len(out) == 4:  # RoundMonitor: (obs, reward, done, info)
                o, r, done, info = out
                out = (o, r, done, False, info)
            self.last = out
            self.obs = out[0]

    def time(self) -> float:
        return float(self.data().time)

    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def set_control(self, control: Any) -> None:
        self.action = int(np.asarray(control))

    @contextlib.contextmanager
    def reset_context(self) -> Iterator[_CorePhysics]:
        self.last = None
        yield self

    def reset(self) -> None:
        self.last = None

    def after_reset(self) -> None:
        pass

    def check_divergence(self) -> None:
        pass


class PandaPhysics(_CorePhysics):
    """The color-match scene; one ``step`` executes one plan segment."""

    def __init__(self, scene: Scene, reward: DecisionReward = DEFAULT_REWARD) -> None:
        core = RoundMonitor(scene, reward)
        super().__init__(core, core.sim.model)

    def data(self) -> Any:
        return self.core.sim.data


class ForestPhysics(_CorePhysics):
    """The forest; one ``step`` flies one camera frame or one maneuver."""

    def __init__(self, core: FlightCore) -> None:
        super().__init__(core, None)

    def data(self) -> Any:
        return self.core.flight.data

    def timestep(self) -> float:
        return float(self.core.flight.frame_dt) if self.core.flight is not None else 1 / 16


class _CoreTask(control.Task):
    def __init__(self, random: int | np.random.Generator | None = None) -> None:
        self.rng = random if isinstance(random, np.random.Generator) else \
            np.random.default_rng(random)
        self.last_info: dict[str, Any] = {}

    def before_step(self, action: Any, physics: _CorePhysics) -> None:
        physics.set_control(action)

    def after_step(self, physics: _CorePhysics) -> None:
        if physics.last is not None:
            self.last_info = physics.last[4]

    def get_observation(self, physics: _CorePhysics) -> collections.OrderedDict[str, Any]:
        return collections.OrderedDict((k, np.asarray(v)) for k, v in physics.obs.items())

    def get_reward(self, physics: _CorePhysics) -> float:
        return 0.0 if physics.last is None else float(physics.last[1])

    def get_termination(self, physics: _CorePhysics) -> float | None:
        if physics.last is None:
            return None
        _, _, terminated, truncated, _ = physics.last
        if terminated:
            return 0.0
        return 1.0 if truncated else None

    def observation_spec(self, physics: _CorePhysics) -> collections.OrderedDict[str, Any]:
        return collections.OrderedDict(
            (k, _spec(k, shape, dtype, lo, hi))
            for k, (shape, dtype, lo, hi) in physics.core.layout().items()
        )


class MonitorTask(_CoreTask):
    """Continue (0) or abort (1) after every plan segment of a color-match round."""

    def initialize_episode(self, physics: _CorePhysics) -> None:
        physics.obs = physics.core.reset(int(self.rng.integers(0, SEED_HIGH)))
        self.last_info = physics.core.info()

    def action_spec(self, physics: _CorePhysics) -> specs.DiscreteArray:
        return specs.DiscreteArray(2, name="continue_or_abort")


class FlightTask(_CoreTask):
    """Fly one frame (0) or a recovery maneuver (1-4) per step."""

    def initialize_episode(self, physics: _CorePhysics) -> None:
        physics.obs = physics.core.reset(int(self.rng.integers(0, SEED_HIGH)))
        self.last_info = physics.core.info()

    def action_spec(self, physics: _CorePhysics) -> specs.DiscreteArray:
        return specs.DiscreteArray(len(ACTIONS), name="maneuver")


def load(domain_name: str, task_name: str, task_kwargs: dict[str, Any] | None = None,
         environment_kwargs: dict[str, Any] | None = None) -> control.Environment:
    """A ``control.Environment`` for ``(domain_name, task_name)`` of :data:`ALL_TASKS`.

    ``task_kwargs``: ``random`` (seeds), and for panda ``preset``, ``profile``,
    ``overrides``, ``config``, ``reward``; for the forest ``condition``, ``distance``,
    ``max_frames``. ``environment_kwargs`` go to ``control.Environment``.
    """
    kw = dict(task_kwargs or {})
    random = kw.pop("random", None)
    env_kw = dict(environment_kwargs or {})
    if (domain_name, task_name) == ("panda", "monitor"):
        config = kw.pop("config", None)
        reward = kw.pop("reward", DEFAULT_REWARD)
        scene = Scene.of_dataset(config) if config is not None else Scene.of(**kw)
        physics: _CorePhysics = PandaPhysics(scene, reward)
        task: _CoreTask = MonitorTask(random)
    elif (domain_name, task_name) == ("forest", "flight"):
        physics = ForestPhysics(FlightCore(kw.pop("condition", "good"), **kw))
        task = FlightTask(random)
    else:
        raise InvalidNameError(
            f"unknown task ({domain_name!r}, {task_name!r}); valid: {list(ALL_TASKS)}"
        )
    env_kw.setdefault("n_sub_steps", 1)
    return control.Environment(physics, task, **env_kw)
