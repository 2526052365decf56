"""The multi-step environments as dm_control.rl.control.Environment, checked with
dm_env.test_utils, over the same physics as the Gymnasium ones."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("dm_control")
from absl.testing import absltest  # noqa: E402
from dm_env import test_utils  # noqa: E402

from datagen.envs import dmc  # noqa: E402
from f2f.errors import InvalidNameError  # noqa: E402


class PandaMonitorContract(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):  # type: ignore[no-untyped-def]
        return dmc.load("panda", "monitor", task_kwargs={"preset": "blur", "random": 0})

    def make_action_sequence(self):  # type: ignore[no-untyped-def]
        for _ in range(12):
            yield np.int64(0)


class ForestFlightContract(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):  # type: ignore[no-untyped-def]
        return dmc.load("forest", "flight", task_kwargs={"random": 3, "distance": 40.0,
                                                         "max_frames": 6})

    def make_action_sequence(self):  # type: ignore[no-untyped-def]
        for _ in range(8):
            yield np.int64(0)


def test_panda_monitor_runs_the_same_round_as_gymnasium() -> None:
    env = dmc.load("panda", "monitor", task_kwargs={"preset": "blur", "random": 1})
    ts = env.reset()
    assert ts.first() and ts.observation["segment"] == 0
    n = 0
    while not ts.last():
        ts = env.step(np.int64(0))
        n += 1
    info = env.task.last_info
    assert n == info["segments"] and info["result_outcome"] == info["outcome"]
    assert ts.reward == (-1.0 if info["failure"] else 1.0) and ts.discount == 0.0
    assert env.physics.model is env.physics.core.sim.model  # one MuJoCo model
    ts = env.reset()
    ts = env.step(np.int64(1))
    assert ts.last() and ts.reward == 0.0


def test_unknown_task_lists_the_valid_ones() -> None:
    with pytest.raises(InvalidNameError, match="monitor"):
        dmc.load("panda", "decide")
