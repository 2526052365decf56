"""Tests of fault injection into frame streams (faults/schedule.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import faults
from f2f.errors import InvalidNameError, InvalidParameterError
from faults import FaultEvent, FaultSchedule

FPS = 16
H, W = 60, 80


def _frame(i: int) -> np.ndarray:
    """Frame i of a synthetic stream: distinct content per frame, no black frame."""
    f = np.full((H, W, 3), 40 + (i % 150), np.uint8)
    f[10:20, (i % 60) : (i % 60) + 10] = (200, 30, 30)
    return f


def _run(sched: FaultSchedule, n: int) -> list[np.ndarray]:
    return [sched(_frame(i), i / FPS) for i in range(n)]


def test_onset_and_duration() -> None:
    sched = FaultSchedule([FaultEvent("dropped_frame", onset=1.0, duration=0.5)], seed=0)
    out = _run(sched, 48)
    black = [not o.any() for o in out]
    assert black == [16 <= i < 24 for i in range(48)]  # 1.0 s <= t < 1.5 s
    for i in range(48):
        if not black[i]:
            assert np.array_equal(out[i], _frame(i))


def test_intermittent_on_off_periods() -> None:
    sched = FaultSchedule([FaultEvent("dropped_frame", onset=0.5, on=0.25, off=0.5)], seed=0)
    black = [not o.any() for o in _run(sched, 64)]
    expect = [i >= 8 and ((i - 8) % 12) < 4 for i in range(64)]  # 4 frames on, 8 off
    assert black == expect


def test_per_frame_probability_is_seeded() -> None:
    ev = FaultEvent("dropped_frame", probability=0.3)
    a = [not o.any() for o in _run(FaultSchedule([ev], seed=1), 2000)]
    b = [not o.any() for o in _run(FaultSchedule([ev], seed=1), 2000)]
    c = [not o.any() for o in _run(FaultSchedule([ev], seed=2), 2000)]
    assert a == b and a != c
    assert abs(np.mean(a) - 0.3) < 6 * math.sqrt(0.3 * 0.7 / 2000)


def test_same_seed_same_bytes_and_fresh_noise_per_frame() -> None:
    ev = FaultEvent("gaussian_noise", {"sigma": 2.0, "mode": "uint8_wrap"})
    a = _run(FaultSchedule([ev], seed=5), 10)
    b = _run(FaultSchedule([ev], seed=5), 10)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    # Same clean frame at two times: different noise.
    s = FaultSchedule([ev], seed=5)
    assert not np.array_equal(s(_frame(0), 0.0), s(_frame(0), 1 / FPS))
    # Independent of call order: frame t depends only on (seed, t).
    s2 = FaultSchedule([ev], seed=5)
    later = s2(_frame(9), 9 / FPS)
    assert np.array_equal(later, a[9])
    assert not np.array_equal(a[0], FaultSchedule([ev], seed=6)(_frame(0), 0.0))


def test_frozen_frame_holds_the_frame_at_onset() -> None:
    sched = FaultSchedule([FaultEvent("frozen_frame", onset=1.0, duration=1.0)], seed=0)
    out = _run(sched, 48)
    for i in range(48):
        expect = _frame(16) if 16 <= i < 32 else _frame(i)
        assert np.array_equal(out[i], expect), i


def test_frozen_frame_hold_previous() -> None:
    sched = FaultSchedule([FaultEvent("frozen_frame", {"hold": "previous"}, onset=1.0,
                                      duration=0.5)], seed=0)
    out = _run(sched, 32)
    for i in range(16, 24):
        assert np.array_equal(out[i], _frame(15))
    assert np.array_equal(out[24], _frame(24))


def test_frozen_intermittent_refreezes_each_run() -> None:
    sched = FaultSchedule([FaultEvent("frozen_frame", on=0.25, off=0.25)], seed=0)
    out = _run(sched, 16)
    assert all(np.array_equal(out[i], _frame(0)) for i in range(4))
    assert all(np.array_equal(out[i], _frame(i)) for i in range(4, 8))
    assert all(np.array_equal(out[i], _frame(8)) for i in range(8, 12))


def test_composition_order() -> None:
    noise = FaultEvent("gaussian_noise", {"sigma": 10.0})
    frozen = FaultEvent("frozen_frame", onset=0.0, duration=1.0)
    # Noise then freeze: the noisy onset frame is repeated unchanged (the paper's code).
    out = _run(FaultSchedule([noise, frozen], seed=3), 8)
    assert all(np.array_equal(out[0], o) for o in out)
    assert not np.array_equal(out[0], _frame(0))
    # Freeze then noise: the held clean frame gets fresh noise every frame.
    out = _run(FaultSchedule([frozen, noise], seed=3), 8)
    assert not np.array_equal(out[0], out[1])
    assert abs(float(out[5].astype(float).mean()) - float(_frame(0).mean())) < 1.0
    # Blur during [0.5, 1) and noise always: both act in the window.
    sched = FaultSchedule([FaultEvent("blur", {"k": 9}, onset=0.5, duration=0.5), noise], seed=3)
    acting = [sched.acting(i / FPS) for i in range(16)]
    assert acting[7] == [False, True] and acting[8] == [True, True]


def test_reset_forgets_the_held_frame() -> None:
    sched = FaultSchedule([FaultEvent("frozen_frame")], seed=0)
    assert np.array_equal(sched(_frame(3), 0.0), _frame(3))
    assert np.array_equal(sched(_frame(4), 0.1), _frame(3))
    with pytest.raises(InvalidParameterError, match="one FaultSchedule per camera"):
        sched(np.zeros((10, 10, 3), np.uint8), 0.2)
    sched.reset()
    assert np.array_equal(sched(_frame(5), 0.3), _frame(5))


def test_state_roundtrip_for_branching() -> None:
    sched = FaultSchedule([FaultEvent("frozen_frame", onset=0.5)], seed=0)
    _run(sched, 10)  # frozen on frame 8 since t = 0.5 s
    state = sched.get_state()
    a = [sched(_frame(i), i / FPS) for i in range(10, 14)]
    sched.reset()
    sched.set_state(state)
    b = [sched(_frame(i), i / FPS) for i in range(10, 14)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert np.array_equal(a[0], _frame(8))


def test_output_is_a_new_array() -> None:
    sched = FaultSchedule([FaultEvent("frozen_frame")], seed=0)
    f = _frame(1)
    a = sched(f, 0.0)
    assert not np.shares_memory(a, f)
    a[...] = 0  # the caller owns its output: the held frame must not change
    assert np.array_equal(sched(_frame(2), 0.1), _frame(1))
    empty = FaultSchedule([], seed=0)
    assert not np.shares_memory(empty(f, 0.0), f)


def test_as_episode_image_transform() -> None:
    sched = FaultSchedule([FaultEvent("blur", {"k": 5}),
                           FaultEvent("gaussian_noise", {"sigma": 2.0, "mode": "uint8_wrap"}),
                           FaultEvent("dropped_frame", onset=5.0)], seed=0)
    t = sched.as_transform()
    a = t(_frame(0), np.random.default_rng(1))
    b = t(_frame(0), np.random.default_rng(1))
    assert np.array_equal(a, b) and a.any()
    expect = faults.apply(faults.apply(_frame(0), "blur", k=5), "gaussian_noise",
                          rng=np.random.default_rng(1), sigma=2.0, mode="uint8_wrap")
    assert np.array_equal(a, expect)
    assert not sched.as_transform(t=6.0)(_frame(0), np.random.default_rng(1)).any()


def test_gray_camera_stream() -> None:
    sched = FaultSchedule([FaultEvent("shot_noise", {"photons": 5.0})], seed=0)
    g = np.full((H, W), 100, np.uint8)
    assert sched(g, 0.0).shape == (H, W)


def test_serialization_roundtrip() -> None:
    sched = FaultSchedule([FaultEvent("blur", {"k": 60}, onset=1.0),
                           FaultEvent("dropped_frame", on=0.1, off=0.2, probability=0.5)],
                          seed=4)
    d = json.loads(sched.to_json())
    assert d["events"][0]["params"] == {"k": 60} and d["events"][0]["duration"] is None
    back = FaultSchedule.from_dict(d)
    assert back.to_dict() == sched.to_dict()
    assert all(np.array_equal(x, y) for x, y in zip(_run(back, 8), _run(sched, 8)))


@pytest.mark.parametrize(("kwargs", "exc"), [
    ({"fault": "nope"}, InvalidNameError),
    ({"fault": "blur", "params": {"k": 0}}, InvalidParameterError),
    ({"fault": "blur", "onset": -1.0}, InvalidParameterError),
    ({"fault": "blur", "on": 0.0}, InvalidParameterError),
    ({"fault": "blur", "probability": 1.5}, InvalidParameterError),
])
def test_invalid_events(kwargs: dict, exc: type) -> None:
    with pytest.raises(exc):
        FaultEvent(**kwargs)


def test_invalid_time_and_seed() -> None:
    with pytest.raises(InvalidParameterError, match="seed"):
        FaultSchedule([], seed=-1)
    with pytest.raises(InvalidParameterError, match="time"):
        FaultSchedule([FaultEvent("blur")], seed=0)(_frame(0), -0.5)
