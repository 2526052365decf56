"""Gymnasium environments of the color-match game: check_env, dataset-row reproduction,
monitored execution equal to the whole round, flags instead of NaN."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import datagen.envs  # noqa: E402,F401  (registers the ids)
from datagen.envs.color_match import ColorMatchDecisionEnv, ColorMatchMonitorEnv  # noqa: E402
from datagen.jobs import run_job  # noqa: E402
from datagen.sample import make_spec  # noqa: E402
from f2f.errors import InvalidNameError, InvalidParameterError  # noqa: E402


@pytest.fixture(scope="module")
def decision() -> ColorMatchDecisionEnv:
    return ColorMatchDecisionEnv(preset="combination", render_mode="rgb_array")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray | str]:
    out = tmp_path_factory.mktemp("envs") / "rows.h5"
    run_job(make_spec(scene="panda", preset="combination", n=3, seed=11), out, workers=1,
            progress=False)
    with h5py.File(out) as f:
        g = f["samples"]
        return {"seed": g["seed"][()], "faulty_rgb": g["faulty_rgb"][()], "mask": g["mask"][()],
                "failure": g["failure"][()], "fault_type": g["fault_type"].asstr()[()],
                "fault_params": g["fault_params"].asstr()[()],
                "config": str(f.attrs["config"])}


def test_ids_are_registered() -> None:
    for env_id in ("f2f/ColorMatchDecision-v0", "f2f/ColorMatchMonitor-v0",
                   "f2f/ForestFlight-v0"):
        assert env_id in gym.registry


def test_decision_passes_check_env(decision: ColorMatchDecisionEnv) -> None:
    check_env(decision)  # spaces, seeding determinism, data not reused, render


def test_monitor_passes_check_env() -> None:
    env = ColorMatchMonitorEnv(preset="blur", render_mode="rgb_array")
    check_env(env)
    env.close()


def test_reset_seed_reproduces_the_dataset_row(decision: ColorMatchDecisionEnv,
                                               dataset: dict) -> None:
    by_config = ColorMatchDecisionEnv(config=dataset["config"])
    for i, seed in enumerate(dataset["seed"]):
        obs, info = decision.reset(seed=int(seed))
        assert np.array_equal(obs["faulty_rgb"], dataset["faulty_rgb"][i])
        assert np.array_equal(obs["mask"], dataset["mask"][i])
        assert info["fault"]["fault"] == dataset["fault_type"][i]
        assert info["fault"]["params"] == json.loads(dataset["fault_params"][i])
        _, reward, terminated, truncated, info = decision.step(0)
        assert terminated and not truncated
        assert info["failure"] == bool(dataset["failure"][i])
        assert reward == (-1.0 if dataset["failure"][i] else 1.0)
        # The stored fault as options, and the file's own config, give the same bytes.
        opts = {"fault": dataset["fault_type"][i], "params": dataset["fault_params"][i]}
        again, _ = decision.reset(seed=int(seed), options=opts)
        assert np.array_equal(again["faulty_rgb"], dataset["faulty_rgb"][i])
        third, _ = by_config.reset(seed=int(seed))
        assert np.array_equal(third["faulty_rgb"], dataset["faulty_rgb"][i])
    by_config.close()


def test_missed_detections_are_flags_not_nan(decision: ColorMatchDecisionEnv) -> None:
    obs, _ = decision.reset(seed=3, options={"fault": "dropped_frame", "params": {}})
    assert obs["pick_valid"] == 0 and obs["place_valid"] == 0 and obs["waypoints_len"] == 0
    assert not obs["pick_image"].any() and not obs["ik_valid"].any()
    for k, v in obs.items():
        assert np.all(np.isfinite(np.asarray(v, dtype=np.float64))), k
    assert decision.observation_space.contains(obs)
    _, reward, *_ = decision.step(0)
    assert reward == -1.0  # a black frame detects nothing: the round fails
    obs, _ = decision.reset(seed=3, options={"fault": "none"})
    assert obs["pick_valid"] == 1 and obs["pick_image"].max() == 255
    assert decision.step(1)[1] == 0.0  # terminate


def test_reset_options_are_validated(decision: ColorMatchDecisionEnv) -> None:
    with pytest.raises(InvalidParameterError, match="valid"):
        decision.reset(seed=1, options={"sigma": 2.0})
    with pytest.raises(InvalidNameError, match="blur"):
        decision.reset(seed=1, options={"fault": "blurr", "params": {}})
    with pytest.raises(InvalidParameterError, match="k"):
        decision.reset(seed=1, options={"fault": "blur", "params": {"k": 0}})
    obs, info = decision.reset(seed=1, options={"severity": 5})
    assert info["fault"]["severity"] == 5
    with pytest.raises(InvalidParameterError, match="reset"):
        decision.step(0)
        decision.step(0)


def test_monitor_continued_to_the_end_is_the_whole_round() -> None:
    # Motion blur: the default pipeline's plan-bearing blur (a box blur there mostly removes
    # the detection, and a round without a plan has no segments to step through).
    env = ColorMatchMonitorEnv(preset="motion")
    for seed in (5, 8):
        obs, info = env.reset(seed=seed)
        assert obs["segment"] == 0 and np.array_equal(obs["wrist_rgb"],
                                                      env.truth.faulty_rgb)  # type: ignore[union-attr]
        done, steps, frames = False, 0, [obs["wrist_rgb"]]
        while not done:
            obs, reward, done, _, info = env.step(0)
            steps += 1
            frames.append(obs["wrist_rgb"])
        assert steps == info["segments"] and info["result_outcome"] == info["outcome"]
        res = env.round.result()  # type: ignore[union-attr]
        assert res.measurements == env.truth.measurements  # type: ignore[union-attr]
        assert reward == (-1.0 if info["failure"] else 1.0)
        assert not np.array_equal(frames[1], frames[-1])  # the wrist camera moved
    obs, _ = env.reset(seed=5)
    env.step(0)
    _, reward, done, _, info = env.step(1)
    assert done and reward == 0.0 and info["aborted"]
    env.close()


# --- the forest ---------------------------------------------------------------------------------

def test_forest_flight_passes_check_env() -> None:
    from datagen.envs.forest import ForestFlightEnv

    env = ForestFlightEnv(condition="good", distance=40.0, max_frames=8,
                          render_mode="rgb_array")
    check_env(env)
    env.close()


def test_forest_state_round_trip_replays_bit_exactly() -> None:
    from datagen.envs.forest_core import ACTIONS

    env = gym.make("f2f/ForestFlight-v0", condition="good", distance=80.0, max_frames=500)
    obs, info = env.reset(seed=5)
    assert obs["rgb"].dtype == np.uint8 and env.observation_space.contains(obs)
    for _ in range(2):
        obs, reward, terminated, truncated, info = env.step(0)
    state = env.unwrapped.get_state()
    first = [env.step(0)[0]["rgb"] for _ in range(3)]
    env.unwrapped.set_state(state)
    again = [env.step(0)[0]["rgb"] for _ in range(3)]
    assert all(np.array_equal(a, b) for a, b in zip(first, again))
    assert info["progress"] > 0 and not info["crashed"]
    obs, reward, terminated, truncated, info = env.step(3)  # a maneuver, flown to its end
    assert info["maneuver"]["name"] == ACTIONS[3] and info["maneuver"]["frames"] > 1
    with pytest.raises(InvalidParameterError, match="action"):
        env.step(9)
    env.close()
