"""Table I's calibration checks: PASS where the point estimate holds, FAIL only where the
sample shows the miss, TOO FEW where it is too small to tell (``make demo``'s 40 samples)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from bench import table1 as T
from datagen import layout as L

# per fault: (successes, failures) per bin, bins in the order of T.BINS
DEMO = {T.BLUR: ((5, 0), (4, 1), (5, 0), (3, 2)),  # ~n = 40: one failure, then none
        T.NOISE: ((6, 0), (5, 1), (2, 4))}
BIG_DROP = {T.BLUR: ((400, 0), (300, 100), (500, 0), (200, 200)),
            T.NOISE: ((500, 10), (400, 100), (90, 3))}


def rows(counts: dict[str, tuple[tuple[int, int], ...]]) -> list[T.BinRow]:
    out = []
    for fault, (_, bins) in T.BINS.items():
        for b, ((lo, hi), (s, f)) in enumerate(zip(bins, counts[fault])):
            out.append(T.BinRow(fault, lo, hi, b == len(bins) - 1, s, f, 0, *T.PAPER[fault][b]))
    return out


def write(path: Path, counts: dict[str, tuple[tuple[int, int], ...]]) -> Path:
    """A file with the columns Table I reads, one row per sample in the middle of its bin."""
    types, params, fail = [], [], []
    for fault, (key, bins) in T.BINS.items():
        for (lo, hi), (s, f) in zip(bins, counts[fault]):
            extra = {"mode": "uint8_wrap"} if fault == T.NOISE else {}
            for y in [0] * s + [1] * f:
                types.append(fault)
                params.append(json.dumps({key: (lo + hi) / 2, **extra}))
                fail.append(y)
    with h5py.File(path, "w") as h:
        g = h.create_group(L.SAMPLES)
        g[L.FAULT_TYPE] = np.array(types, dtype=h5py.string_dtype())
        g[L.FAULT_PARAMS] = np.array(params, dtype=h5py.string_dtype())
        g[L.FAILURE] = np.array(fail, np.uint8)
        g[L.FAILURE_CLEAN] = np.zeros(len(fail), np.uint8)
        g[L.WAYPOINTS_LEN] = np.ones(len(fail), np.int32)
    return path


def test_a_small_sample_is_too_few_to_judge_not_a_failure() -> None:
    v = dict((t.split(":")[0] if "monoton" in t else t, x) for t, x in T.verdicts(rows(DEMO)))
    assert v["Blur, K"] == T.TOO_FEW and v["Noise, V"] == T.PASS
    text = next(t for t, _ in T.verdicts(rows(DEMO)) if t.startswith("Blur, K: failure"))
    assert "[60, 65) 0/5 below [55, 60) 1/5" in text and "too few samples to judge" in text
    assert T.FAIL not in v.values()


def test_a_real_failure_still_fails() -> None:
    """A significant decrease and a target range outside the bin's 95 % interval FAIL."""
    v = T.verdicts(rows(BIG_DROP))
    by = {t: x for t, x in v}
    mono = [x for t, x in v if "monotonically" in t]
    assert mono == [T.FAIL, T.FAIL]
    top = next(t for t in by if t.startswith("Noise, V in [2.5, 3]"))
    assert by[top] == T.FAIL and "95% CI [1.1%, 9.1%]" in top
    # the same miss on a small bin: the interval reaches the range
    small = dict(BIG_DROP, **{T.NOISE: ((5, 0), (4, 1), (4, 1))})
    top = next((t, x) for t, x in T.verdicts(rows(small)) if t.startswith("Noise, V in [2.5"))
    assert top[1] == T.TOO_FEW and "reaches it" in top[0]
    assert T.decrease_p(*rows(BIG_DROP)[1:3]) < 1e-30


def test_the_command_prints_the_verdicts_and_check_still_needs_every_pass(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    demo = write(tmp_path / "demo.h5", DEMO)
    args = argparse.Namespace(files=[demo], plot=None, check=False)
    assert T.main(args) == 0
    out = capsys.readouterr().out
    assert "TOO FEW  Blur, K: failure rate rises monotonically" in out
    assert "FAIL" not in out
    assert T.main(argparse.Namespace(files=[demo], plot=None, check=True)) == 1
    good = dict(DEMO, **{T.BLUR: ((5, 0), (5, 0), (4, 1), (3, 2))})
    assert T.main(argparse.Namespace(files=[write(tmp_path / "g.h5", good)], plot=None,
                                     check=True)) == 0
    bad = write(tmp_path / "bad.h5", BIG_DROP)
    assert T.main(argparse.Namespace(files=[bad], plot=None, check=False)) == 0
    assert "FAIL     Blur, K: failure rate rises monotonically" in capsys.readouterr().out
