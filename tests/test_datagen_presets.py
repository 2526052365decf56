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
