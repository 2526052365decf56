"""learn.stats and learn.metrics on synthetic predictions with a known answer."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn.metrics import (
    average_precision_score,
    precision_recall_fscore_support,
    roc_auc_score,
)

from learn.metrics import best_f1_threshold, calibration
from learn.stats import (
    _counts_metrics,
    _rank_metrics,
    bootstrap,
    holm,
    majority,
    mcnemar,
    paired_difference,
    percentile_ci,
    significance_ranking,
)


def _pair(b: int, c: int, both: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Correctness vectors with b items only A got right and c items only B got right."""
    a = np.r_[np.ones(b), np.zeros(c), np.ones(both), np.zeros(3)].astype(bool)
    bb = np.r_[np.zeros(b), np.ones(c), np.ones(both), np.zeros(3)].astype(bool)
    return a, bb


def test_mcnemar_exact_known_values() -> None:
    t = mcnemar(*_pair(1, 9))
    assert (t.b, t.c) == (1, 9)
    assert t.p == pytest.approx(2 * (1 + 10) / 1024)  # 2 * P(X <= 1), X ~ Bin(10, 1/2)
    assert mcnemar(*_pair(10, 0)).p == pytest.approx(2 / 1024)
    assert mcnemar(*_pair(6, 6)).p == pytest.approx(1.0)
    assert mcnemar(*_pair(0, 0)).p == 1.0  # no discordant items
    with pytest.raises(ValueError, match="items"):
        mcnemar(np.ones(3), np.ones(4))


def test_mcnemar_size_under_the_null() -> None:
    """Two classifiers with the same error rate: the exact test rejects at most ~5%."""
    rng = np.random.default_rng(1)
    rejections = sum(mcnemar(rng.random(300) < 0.8, rng.random(300) < 0.8).p < 0.05
                     for _ in range(400))
    assert rejections / 400 <= 0.07


def test_holm_known_values() -> None:
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03]), [0.03, 0.06, 0.06])
    np.testing.assert_allclose(holm([0.5, 0.9]), [1.0, 1.0])
    assert holm([]).shape == (0,)


def test_weighted_metrics_equal_sklearn_with_sample_weight() -> None:
    rng = np.random.default_rng(2)
    n = 200
    y = rng.random(n) < 0.3
    score = np.round(rng.random(n) + 0.4 * y, 2)  # ties on purpose
    pred = score >= 0.6
    w = rng.multinomial(n, np.full(n, 1 / n), size=4).astype(float)
    counts = _counts_metrics(w, y, pred)
    ranks = _rank_metrics(w, y, score)
    for i in range(4):
        p, r, f, _ = precision_recall_fscore_support(y, pred, average="binary",
                                                     sample_weight=w[i], zero_division=0)
        assert counts["precision"][i] == pytest.approx(p)
        assert counts["recall"][i] == pytest.approx(r)
        assert counts["f1"][i] == pytest.approx(f)
        assert ranks["roc_auc"][i] == pytest.approx(roc_auc_score(y, score, sample_weight=w[i]))
        assert ranks["pr_auc"][i] == pytest.approx(
            average_precision_score(y, score, sample_weight=w[i]))


def test_bootstrap_identical_models_differ_by_exactly_zero() -> None:
    rng = np.random.default_rng(3)
    y = rng.random(500) < 0.3
    pred = rng.random(500) < 0.4
    reps = bootstrap(y, {"a": pred, "b": pred.copy()}, n_resamples=300,
                     rng=np.random.default_rng(0))
    d = paired_difference(reps["a"]["f1"], reps["b"]["f1"])
    assert (d.mean, d.lo, d.hi, d.p) == (0.0, 0.0, 0.0, 1.0)


def test_bootstrap_finds_a_known_difference() -> None:
    """A is right on every item; B misses 20% of the failures: F1 1.0 vs 0.889."""
    rng = np.random.default_rng(4)
    y = np.r_[np.ones(200), np.zeros(800)].astype(bool)
    a = y.copy()
    b = y.copy()
    b[rng.choice(200, 40, replace=False)] = False
    reps = bootstrap(y, {"a": a, "b": b}, n_resamples=1000, rng=np.random.default_rng(1))
    assert percentile_ci(reps["a"]["f1"]) == (1.0, 1.0)
    true_diff = 1.0 - 2 * 160 / (2 * 160 + 40)
    d = paired_difference(reps["a"]["f1"], reps["b"]["f1"])
    assert d.lo > 0 and d.lo < true_diff < d.hi and d.p < 0.01
    assert mcnemar(a == y, b == y).p < 1e-6


def _draw(rng: np.random.Generator, n: int, tpr: float, fpr: float, prev: float
          ) -> tuple[np.ndarray, np.ndarray]:
    y = rng.random(n) < prev
    u = rng.random(n)
    return y, np.where(y, u < tpr, u < fpr)


def test_bootstrap_ci_covers_the_true_f1() -> None:
    """A classifier with known TPR/FPR on test sets drawn from a known population: the
    95% interval of F1 covers the population F1 in about 95% of draws."""
    tpr, fpr, prev, n = 0.7, 0.1, 0.3, 400
    tp, fp, fn = prev * tpr, (1 - prev) * fpr, prev * (1 - tpr)
    true_f1 = 2 * tp / (2 * tp + fp + fn)
    rng = np.random.default_rng(5)
    hits = 0
    sims = 200
    for i in range(sims):
        y, pred = _draw(rng, n, tpr, fpr, prev)
        reps = bootstrap(y, {"m": pred}, n_resamples=400, rng=np.random.default_rng(i))
        lo, hi = percentile_ci(reps["m"]["f1"])
        hits += lo <= true_f1 <= hi
    assert 0.89 <= hits / sims <= 0.99


def test_paired_difference_size_and_power() -> None:
    """Equal classifiers: p < 0.05 in ~5% of draws; TPR 0.8 vs 0.55: almost always."""
    rng = np.random.default_rng(6)
    null_rej = power = 0
    sims = 150
    for i in range(sims):
        y = rng.random(400) < 0.3
        u, v = rng.random(400), rng.random(400)
        a = np.where(y, u < 0.7, u < 0.1)
        b = np.where(y, v < 0.7, v < 0.1)
        c = np.where(y, v < 0.45, v < 0.1)
        reps = bootstrap(y, {"a": a, "b": b, "c": c}, n_resamples=400,
                         rng=np.random.default_rng(i))
        null_rej += paired_difference(reps["a"]["f1"], reps["b"]["f1"]).p < 0.05
        power += paired_difference(reps["a"]["f1"], reps["c"]["f1"]).p < 0.05
    assert null_rej / sims <= 0.10
    assert power / sims >= 0.85


def test_bootstrap_resamples_runs() -> None:
    """Two runs with F1 1.0 and 0.0 on every resample: with run resampling the replicate
    mean varies; without it, it is always their mean 0.5."""
    y = np.r_[np.ones(50), np.zeros(50)].astype(bool)
    runs = np.stack([y, ~y])
    with_runs = bootstrap(y, {"m": runs}, n_resamples=200, rng=np.random.default_rng(0))
    without = bootstrap(y, {"m": runs}, n_resamples=200, rng=np.random.default_rng(0),
                        resample_runs=False)
    assert np.all(without["m"]["f1"] == 0.5)
    assert set(np.unique(with_runs["m"]["f1"])) == {0.0, 0.5, 1.0}
    with pytest.raises(ValueError, match="items"):
        bootstrap(y, {"m": y[:10]})


def test_significance_ranking_orders_only_significant_pairs() -> None:
    est = {"a": 0.9, "b": 0.85, "c": 0.6, "d": 0.55}
    better = {("a", "c"): True, ("a", "d"): True, ("b", "d"): True}
    ranked = {r.name: r for r in significance_ranking(est, better)}
    assert ranked["a"].rank == 1 and ranked["b"].rank == 1  # a vs b: not significant
    assert ranked["c"].rank == 2 and ranked["d"].rank == 3
    assert ranked["a"].tied_with == ("b",) and set(ranked["c"].tied_with) == {"b", "d"}


def test_majority_breaks_ties_by_probability() -> None:
    pred = np.array([[1, 0, 1, 0], [1, 0, 0, 1], [0, 0, 1, 1]])
    np.testing.assert_array_equal(majority(pred), [True, False, True, True])
    even = np.array([[1, 0], [0, 1]])
    prob = np.array([[0.9, 0.1], [0.3, 0.6]])
    np.testing.assert_array_equal(majority(even, prob), [True, False])


def _brute_best_f1_threshold(y: np.ndarray, s: np.ndarray) -> float:
    """The lowest distinct score with the best F1 of ``s >= t`` (one metric call each)."""
    best_t, best_f = float(np.max(s)), -1.0
    for t in np.unique(s):
        f = precision_recall_fscore_support(y, (s >= t).astype(int), average="binary",
                                            zero_division=0)[2]
        if f > best_f:
            best_f, best_t = float(f), float(t)
    return best_t


def test_best_f1_threshold_is_the_midpoint_below_the_exhaustive_search() -> None:
    rng = np.random.default_rng(7)
    for _ in range(15):
        n = int(rng.integers(5, 120))
        y = rng.random(n) < rng.uniform(0.05, 0.6)
        s = np.round(rng.random(n) + 0.5 * y, int(rng.integers(1, 4)))  # many ties
        t = _brute_best_f1_threshold(y, s)
        below = s[s < t]
        want = 0.5 * (t + below.max()) if len(below) else t
        thr = best_f1_threshold(y, s)
        assert thr == pytest.approx(want)
        # on the given samples it decides exactly as the edge threshold does
        np.testing.assert_array_equal(s >= thr, s >= t)
    # separated scores: halfway between the highest negative and the lowest positive
    assert best_f1_threshold([0, 1, 1], [0.2, 0.7, 0.9]) == pytest.approx(0.45)
    assert best_f1_threshold([1, 1], [0.7, 0.9]) == 0.7  # no score below: the edge itself
    assert best_f1_threshold([0, 0], [0.3, 0.1]) == 0.1  # no positives: the lowest score
    assert best_f1_threshold([], []) == 0.0


def test_calibration_known_values() -> None:
    y = np.array([0, 1, 0, 1])
    c = calibration(y, np.full(4, 0.8), n_bins=10)
    assert c["brier"] == pytest.approx((0.64 + 0.04 + 0.64 + 0.04) / 4)
    assert c["ece"] == pytest.approx(0.3)  # one bin: |0.5 - 0.8|
    assert c["reliability"] == [{"lo": pytest.approx(0.7), "hi": pytest.approx(0.8), "n": 4,
                                 "mean_prob": 0.8, "failure_rate": 0.5}]
    rng = np.random.default_rng(8)
    p = rng.random(20000)
    calibrated = calibration(rng.random(20000) < p, p, n_bins=10)
    assert calibrated["ece"] < 0.02
    assert sum(b["n"] for b in calibrated["reliability"]) == 20000
    assert math.isnan(calibration([], [])["ece"])
