"""Uncertainty and paired comparisons of classifiers evaluated on the same test items.

A benchmark's claim "A beats B" holds only when the difference survives the noise of a
finite test set and of training. This module gives the three tools the predictor benchmark
(``f2f bench paper1``) uses:

- :func:`bootstrap` -- one resampling of the test items shared by every model (so
  differences are *paired*), and of each model's training runs (init seeds), giving a
  replicate distribution of precision, recall, F1, accuracy, ROC AUC and PR AUC per model;
  :func:`percentile_ci` and :func:`paired_difference` read CIs and p-values off it.
- :func:`mcnemar` -- McNemar's exact test (binomial on the discordant items, via
  ``scipy.stats.binomtest``) of two classifiers' errors on the same items.
- :func:`holm` -- Holm's step-down adjustment for a family of pairwise tests, and
  :func:`significance_ranking` -- ranks that order only significantly different models.

Usage::

    reps = bootstrap(y, {"mfp": pred_mfp, "fino": pred_fino}, rng=np.random.default_rng(0))
    lo, hi = percentile_ci(reps["mfp"]["f1"])
    d = paired_difference(reps["mfp"]["f1"], reps["fino"]["f1"])   # .lo, .hi, .p
    t = mcnemar(pred_mfp[0] == y, pred_fino[0] == y)               # .b, .c, .p
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.stats import binomtest

METRICS: tuple[str, ...] = ("precision", "recall", "f1", "accuracy", "roc_auc", "pr_auc")


class McNemar(NamedTuple):
    """McNemar's exact test of two classifiers on the same items."""

    b: int  # items A got right and B got wrong
    c: int  # items A got wrong and B got right
    n: int  # items compared
    p: float  # two-sided exact p-value (binomial, discordant items, p = 0.5)


class Difference(NamedTuple):
    """A paired bootstrap difference A - B of one metric."""

    mean: float  # mean of the replicate differences
    lo: float  # percentile CI
    hi: float
    p: float  # two-sided bootstrap p-value of "no difference" (resolution 1 / n_resamples)


def mcnemar(correct_a: npt.ArrayLike, correct_b: npt.ArrayLike) -> McNemar:
    """McNemar's exact test: are A's and B's error rates on the same items different?

    Under the null, an item that exactly one of the two gets right is equally likely to be
    A's or B's, so b ~ Binomial(b + c, 1/2). No discordant items: p = 1.
    """
    a = np.asarray(correct_a, dtype=bool).ravel()
    b_ = np.asarray(correct_b, dtype=bool).ravel()
    if a.shape != b_.shape:
        raise ValueError(f"the two classifiers were scored on {a.size} and {b_.size} items")
    b = int(np.sum(a & ~b_))
    c = int(np.sum(~a & b_))
    p = 1.0 if b + c == 0 else float(binomtest(b, b + c, 0.5).pvalue)
    return McNemar(b, c, int(a.size), p)


def holm(pvalues: Sequence[float] | npt.ArrayLike) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values (same order as given), capped at 1."""
    p = np.asarray(pvalues, dtype=np.float64).ravel()
    m = len(p)
    if m == 0:
        return p
    order = np.argsort(p, kind="stable")
    adj = np.maximum.accumulate(np.minimum(1.0, (m - np.arange(m)) * p[order]))
    out = np.empty(m)
    out[order] = adj
    return out


def majority(pred: npt.ArrayLike, prob: npt.ArrayLike | None = None,
             threshold: float = 0.5) -> np.ndarray:
    """(n,) consensus of R runs' 0/1 predictions (R, n): the majority; an even split goes
    to the mean probability (``prob`` (R, n)) against ``threshold`` (failure when absent)."""
    p = np.atleast_2d(np.asarray(pred, dtype=np.float64))
    share = p.mean(axis=0)
    out = share > 0.5
    tie = share == 0.5
    if tie.any():
        out[tie] = (np.atleast_2d(np.asarray(prob, dtype=np.float64)).mean(axis=0)[tie]
                    >= threshold) if prob is not None else True
    return out


def _safe_div(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.divide(a, b, out=np.zeros_like(a, dtype=np.float64), where=b > 0)


def _counts_metrics(w: np.ndarray, y: np.ndarray, pred: np.ndarray) -> dict[str, np.ndarray]:
    """Weighted precision/recall/F1/accuracy; w (B, n) item weights, pred (n,) bool."""
    tp = w @ (pred & y).astype(np.float64)
    fp = w @ (pred & ~y).astype(np.float64)
    fn = w @ (~pred & y).astype(np.float64)
    tot = w.sum(axis=1)
    return {"precision": _safe_div(tp, tp + fp), "recall": _safe_div(tp, tp + fn),
            "f1": _safe_div(2 * tp, 2 * tp + fp + fn),
            "accuracy": _safe_div(tot - fp - fn, tot)}


def _rank_metrics(w: np.ndarray, y: np.ndarray, score: np.ndarray) -> dict[str, np.ndarray]:
    """Weighted ROC AUC (ties count one half) and average precision (sklearn's definition:
    sum over thresholds of recall increase x precision); w (B, n), score (n,)."""
    order = np.argsort(-score, kind="stable")  # descending: thresholds from high to low
    s, ys, ws = score[order], y[order], w[:, order]
    starts = np.flatnonzero(np.r_[True, s[1:] != s[:-1]])  # groups of tied scores
    g_pos = np.add.reduceat(ws * ys, starts, axis=1)  # (B, g) positive weight per score
    g_neg = np.add.reduceat(ws * ~ys, starts, axis=1)
    tp, fp = np.cumsum(g_pos, axis=1), np.cumsum(g_neg, axis=1)
    p_tot, n_tot = tp[:, -1], fp[:, -1]
    neg_below = n_tot[:, None] - fp  # negatives scored strictly lower than each group
    auc = _safe_div(np.sum(g_pos * (neg_below + 0.5 * g_neg), axis=1), p_tot * n_tot)
    ap = _safe_div(np.sum(g_pos * _safe_div(tp, tp + fp), axis=1), p_tot)
    both = (p_tot > 0) & (n_tot > 0)
    return {"roc_auc": np.where(both, auc, np.nan), "pr_auc": np.where(p_tot > 0, ap, np.nan)}


def bootstrap(  # noqa: PLR0913
    y_true: npt.ArrayLike,
    preds: Mapping[str, npt.ArrayLike],
    scores: Mapping[str, npt.ArrayLike] | None = None,
    n_resamples: int = 2000,
    rng: np.random.Generator | None = None,
    resample_runs: bool = True,
    chunk: int = 250,
) -> dict[str, dict[str, np.ndarray]]:
    """Replicates of each model's metrics under one shared resampling of the test items.

    Args:
        y_true: (n,) 0/1 labels of the pooled test items.
        preds: model -> (R, n) 0/1 predictions of its R training runs on those items (R may
            differ between models; (n,) is one run).
        scores: model -> (R, n) scores for ROC AUC / PR AUC (omitted: those are not computed).
        n_resamples: bootstrap replicates B.
        rng: the generator (default: seed 0).
        resample_runs: also resample each model's runs (independently per model), so the
            spread includes training (init) noise as well as test-set noise.
        chunk: replicates computed at once (memory: chunk x n floats).

    Returns:
        model -> metric -> (B,) replicate values: the mean over the (resampled) runs of the
        metric on the resampled items. Item weights (multinomial counts) are the same for
        every model in a replicate, so ``reps[a][m] - reps[b][m]`` is a paired difference.
    """
    y = np.asarray(y_true).astype(bool).ravel()
    n = len(y)
    if n == 0:
        raise ValueError("no test items to resample")
    rng = rng if rng is not None else np.random.default_rng(0)
    p_runs = {k: np.atleast_2d(np.asarray(v)).astype(bool) for k, v in preds.items()}
    s_runs = {k: np.atleast_2d(np.asarray(v, dtype=np.float64))
              for k, v in (scores or {}).items()}
    for k, v in [*p_runs.items(), *s_runs.items()]:
        if v.shape[1] != n:
            raise ValueError(f"{k}: predictions for {v.shape[1]} items, labels for {n}")
    for k in s_runs:
        if k not in p_runs or s_runs[k].shape[0] != p_runs[k].shape[0]:
            raise ValueError(f"{k}: scores and predictions must cover the same runs")
    names = list(p_runs)
    metrics = [m for m in METRICS if m not in ("roc_auc", "pr_auc")]
    out = {k: {m: np.empty(n_resamples) for m in
               metrics + (["roc_auc", "pr_auc"] if k in s_runs else [])} for k in names}
    uniform = np.full(n, 1.0 / n)
    for start in range(0, n_resamples, chunk):
        b = min(chunk, n_resamples - start)
        w = rng.multinomial(n, uniform, size=b).astype(np.float64)  # (b, n) item counts
        for k in names:
            r = p_runs[k].shape[0]
            pick = (rng.integers(0, r, size=(b, r)) if resample_runs and r > 1
                    else np.broadcast_to(np.arange(r), (b, r)))
            per_run: dict[str, list[np.ndarray]] = {}
            for j in range(r):
                vals = _counts_metrics(w, y, p_runs[k][j])
                if k in s_runs:
                    vals |= _rank_metrics(w, y, s_runs[k][j])
                for m, v in vals.items():
                    per_run.setdefault(m, []).append(v)
            for m, lst in per_run.items():
                arr = np.stack(lst, axis=1)  # (b, r)
                out[k][m][start:start + b] = np.take_along_axis(arr, pick, axis=1).mean(1)
    return out


def percentile_ci(reps: npt.ArrayLike, level: float = 0.95) -> tuple[float, float]:
    """The central ``level`` percentile interval of bootstrap replicates (NaNs dropped)."""
    r = np.asarray(reps, dtype=np.float64)
    r = r[np.isfinite(r)]
    if len(r) == 0:
        return float("nan"), float("nan")
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(r, [a, 1.0 - a])
    return float(lo), float(hi)


def paired_difference(reps_a: npt.ArrayLike, reps_b: npt.ArrayLike,
                      level: float = 0.95) -> Difference:
    """CI and two-sided p-value of A - B from replicates of one shared resampling.

    p = 2 x min(share of replicates with a difference <= 0, share >= 0), capped at 1: the
    smallest level at which the percentile interval would exclude zero.
    """
    d = np.asarray(reps_a, dtype=np.float64) - np.asarray(reps_b, dtype=np.float64)
    d = d[np.isfinite(d)]
    if len(d) == 0:
        return Difference(float("nan"), float("nan"), float("nan"), float("nan"))
    lo, hi = percentile_ci(d, level)
    p = min(1.0, 2.0 * min(float(np.mean(d <= 0)), float(np.mean(d >= 0))))
    return Difference(float(d.mean()), lo, hi, p)


class Ranked(NamedTuple):
    """One model's place in a significance-aware ranking."""

    name: str
    estimate: float
    rank: int  # 1 + number of models significantly better than this one
    better_than: tuple[str, ...]  # significantly better than these
    worse_than: tuple[str, ...]  # significantly worse than these
    tied_with: tuple[str, ...]  # no significant difference either way


def significance_ranking(estimates: Mapping[str, float],
                         better: Mapping[tuple[str, str], bool]) -> list[Ranked]:
    """Ranks that order only significantly different models.

    Args:
        estimates: model -> point estimate (higher is better); sets the listing order only.
        better: (a, b) -> True when a is significantly better than b (absent: not).

    A model's rank is 1 + the number of models significantly better than it, so models
    that no test separates share a rank or overlap, and a rank never rests on a
    difference the tests did not find.
    """
    names = sorted(estimates, key=lambda k: -estimates[k])
    out = []
    for a in names:
        bt = tuple(b for b in names if b != a and better.get((a, b), False))
        wt = tuple(b for b in names if b != a and better.get((b, a), False))
        tied = tuple(b for b in names if b != a and b not in bt and b not in wt)
        out.append(Ranked(a, float(estimates[a]), 1 + len(wt), bt, wt, tied))
    return sorted(out, key=lambda r: (r.rank, -r.estimate))
