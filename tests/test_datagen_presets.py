"""Presets draw the paper's fault distributions from each sample's own seed."""

from __future__ import annotations

import numpy as np
import pytest

from datagen.presets import get_preset, presets
from datagen.sample import draw_fault, make_spec, sample_seed
from f2f.errors import InvalidNameError, InvalidParameterError


def test_sample_seed_rule() -> None:
    s = [sample_seed(3, i) for i in range(1000)]
    assert len(set(s)) == 1000
    assert sample_seed(3, 5) == int(np.random.SeedSequence([3, 5]).generate_state(1)[0])
    assert sample_seed(4, 5) != sample_seed(3, 5)


def test_paper_presets_ranges() -> None:
    ks = [draw_fault("blur", sample_seed(0, i)).params["k"] for i in range(2000)]
    assert min(ks) == 50 and max(ks) == 70 and all(isinstance(k, int) for k in ks)
    sig = [draw_fault("noise", sample_seed(0, i)) for i in range(2000)]
    assert all(d.fault == "gaussian_noise" and d.params["mode"] == "uint8_wrap" for d in sig)
    s = np.asarray([d.params["sigma"] for d in sig])
    assert 1.5 <= s.min() < 1.55 and 2.95 < s.max() <= 3.0
    comb = [draw_fault("combination", sample_seed(0, i)).fault for i in range(2000)]
    assert 0.45 < comb.count("blur") / 2000 < 0.55
    assert draw_fault("clean", 1).fault == "none"


def test_draw_is_a_pure_function_of_the_seed() -> None:
    assert draw_fault("combination", 12345) == draw_fault("combination", 12345)


def test_every_fault_has_a_preset() -> None:
    import faults

    table = presets()
    for name in faults.names():
        key = name if name not in ("blur", "noise", "combination", "clean") else f"{name}_severity"
        d = table[key].draw(np.random.default_rng(0))
        assert d.fault == name and 1 <= d.severity <= 5
        faults.make_transform(d.fault, **d.params)  # valid parameters


def test_unknown_names_list_the_valid_ones() -> None:
    with pytest.raises(InvalidNameError, match="combination"):
        get_preset("blurr")
    with pytest.raises(InvalidParameterError, match="panda"):
        make_spec(scene="kitchen", preset="blur", n=1, seed=0)
    with pytest.raises(InvalidParameterError, match="camera"):
        make_spec(scene="panda", preset="blur", n=1, seed=0, overrides=("cameraa.fovy=40",))


def test_motion_preset_draws_a_recorded_streak_per_seed() -> None:
    import faults
    from datagen.presets import MOTION, MOTION_LENGTH_RANGE

    draws = [draw_fault("motion", sample_seed(5, i)) for i in range(500)]
    assert draws[7] == draw_fault("motion", sample_seed(5, 7))  # a pure function of the seed
    lo, hi = MOTION_LENGTH_RANGE
    length = np.asarray([d.params["length"] for d in draws])
    angle = np.asarray([d.params["angle"] for d in draws])
    assert all(d.fault == MOTION and d.params["sigma"] is None for d in draws)
    assert lo <= length.min() < lo + 1 and hi - 1 < length.max() <= hi
    assert -180 <= angle.min() < -170 and 170 < angle.max() < 180
    faults.make_transform(MOTION, **draws[0].params)  # valid parameters


def test_combination_motion_is_half_motion_half_paper_noise() -> None:
    draws = [draw_fault("combination_motion", sample_seed(0, i)) for i in range(2000)]
    kinds = [d.fault for d in draws]
    assert set(kinds) == {"motion_blur", "gaussian_noise"}
    assert 0.45 < kinds.count("motion_blur") / 2000 < 0.55
    assert all(d.params["mode"] == "uint8_wrap" for d in draws if d.fault == "gaussian_noise")
    assert all(d.params["sigma"] is None and 8 <= d.params["length"] <= 40
               for d in draws if d.fault == "motion_blur")
    assert draws[3] == draw_fault("combination_motion", sample_seed(0, 3))


def test_motion_length_range_is_checked_in_one_line() -> None:
    from datagen.presets import motion_draw

    for bad in ((20.0, 10.0), (0.0, 30.0), (10.0, 300.0)):
        with pytest.raises(InvalidParameterError, match="1 <= lo < hi <= 256") as e:
            motion_draw(bad)
        assert "\n" not in str(e.value)


def test_motion_streak_moves_the_blob_centroid_by_half_its_length() -> None:
    """The preset's premise: a one-sided streak of length L along angle a moves a blob's
    centroid by L / 2 against a (the pose is the exposure start's) and stretches it by L."""
    import cv2

    import faults

    img = np.zeros((200, 240, 3), np.uint8)
    img[80:120, 100:140] = (200, 30, 30)  # a 40 px red square
    for length, angle in ((30.0, 0.0), (24.0, 90.0), (20.0, 45.0)):
        out = faults.make_transform("motion_blur", length=length, sigma=None, angle=angle)(
            img, np.random.default_rng(0))
        on = (out[..., 0] > 0).astype(np.uint8)
        m = cv2.moments(on, binaryImage=True)
        cx, cy = m["m10"] / m["m00"], m["m01"] / m["m00"]
        a = np.radians(angle)
        shift = np.array([cx - 119.5, cy - 99.5])
        np.testing.assert_allclose(shift, -length / 2 * np.array([np.cos(a), -np.sin(a)]),
                                   atol=1.0)
        if angle == 0.0:  # stretched by L against the motion, not widened across it
            assert abs(int(on.any(axis=0).sum()) - (40 + length)) <= 1
            assert int(on.any(axis=1).sum()) == 40


def test_motion_sample_is_the_same_bytes_per_seed() -> None:
    """A motion sample's fault, image and label depend on its seed alone, not on what the
    process ran before (the streak direction comes from the preset's stream, not a global)."""
    from datagen.sample import SampleMaker

    maker = SampleMaker(make_spec(scene="panda", preset="motion", n=2, seed=3, profile="paper"))
    first = maker.make(0)
    maker.make(1)
    again = maker.make(0)
    assert first["fault_params"] == again["fault_params"]
    assert '"sigma": null' in first["fault_params"]
    for key in ("faulty_rgb", "pick_xyz", "waypoints"):
        np.testing.assert_array_equal(first[key], again[key])
    assert first["outcome"] == again["outcome"] and first["failure"] == again["failure"]
    assert not np.array_equal(first["faulty_rgb"], first["clean_rgb"])
