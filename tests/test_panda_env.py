"""The dm_env interface follows the dm_env contract and rewards from ground truth."""

import numpy as np
import pytest

dm_env = pytest.importorskip("dm_env")
from absl.testing import absltest  # noqa: E402
from dm_env import test_utils  # noqa: E402

from sim.panda.env import ColorMatchEnv  # noqa: E402


@pytest.fixture(scope="module")
def env():
    return ColorMatchEnv(seeds=range(1000))


def test_specs_and_first_observation(env):
    ts = env.reset()
    assert ts.first()
    spec = env.observation_spec()
    for k, s in spec.items():
        s.validate(ts.observation[k])
    assert env.action_spec().num_values == 2


def test_reward_matches_ground_truth(env):
    env.reset()
    ts = env.step(ColorMatchEnv.PROCEED)
    assert ts.last()
    expected = -1.0 if env.last_result.failure else 1.0
    assert ts.reward == pytest.approx(expected)
    env.reset()
    assert env.step(ColorMatchEnv.TERMINATE).reward == pytest.approx(0.0)
    with pytest.raises(Exception, match="PROCEED"):
        env.reset()
        env.step(7)


def test_blacked_out_camera_fails_the_round():
    # A dropped frame (all black) detects nothing: the round fails in simulation.
    env = ColorMatchEnv(seeds=[3], fault_for_seed=lambda s: lambda rgb, rng: np.zeros_like(rgb))
    env.reset()
    ts = env.step(ColorMatchEnv.PROCEED)
    assert env.last_result.failure and ts.reward == pytest.approx(-1.0)


class TestContract(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return ColorMatchEnv(seeds=range(100, 1000))

    def make_action_sequence(self):
        for _ in range(4):
            yield np.int64(ColorMatchEnv.PROCEED)
