"""Uncertainty for recovery rates: bootstrap intervals, paired differences, clustering.

Failures in one forest share its light and layout, so they are not independent: every
interval here can resample whole forests (``groups``), the cluster bootstrap, which is wider
and honest when a few forests dominate. Paired differences compare two policies on the
same failures (the same resampled rows for both).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from f2f.errors import InvalidParameterError


class Interval(NamedTuple):
    mean: float
    lo: float
    hi: float
    n: int

    def as_dict(self) -> dict[str, float]:
        return {"mean": self.mean, "lo": self.lo, "hi": self.hi, "n": self.n}

    def __str__(self) -> str:
        return f"{self.mean:.3f} [{self.lo:.3f}, {self.hi:.3f}]"


def _resample_index(
    n: int, groups: np.ndarray | None, rng: np.random.Generator, reps: int
) -> list[np.ndarray]:
    if groups is None:
        return [rng.integers(0, n, n) for _ in range(reps)]
    keys, inv = np.unique(groups, return_inverse=True)
    members = [np.flatnonzero(inv == k) for k in range(len(keys))]
    out = []
    for _ in range(reps):
        pick = rng.integers(0, len(keys), len(keys))
        out.append(np.concatenate([members[k] for k in pick]))
    return out


def bootstrap_mean(
    values: npt.ArrayLike, rng: np.random.Generator, groups: npt.ArrayLike | None = None,
    reps: int = 2000, level: float = 0.95,
) -> Interval:
    """Mean of ``values`` (n,) with a percentile bootstrap interval (whole groups resampled
    when ``groups`` is given)."""
    v = np.asarray(values, float)
    if len(v) == 0:
        raise InvalidParameterError("bootstrap of an empty sample; collect more failures")
    g = None if groups is None else np.asarray(groups)
    means = np.array([v[i].mean() for i in _resample_index(len(v), g, rng, reps)])
    a = (1.0 - level) / 2.0
    return Interval(float(v.mean()), float(np.quantile(means, a)),
                    float(np.quantile(means, 1 - a)), len(v))


def bootstrap_auc(
    y: npt.ArrayLike, score: npt.ArrayLike, rng: np.random.Generator,
    groups: npt.ArrayLike | None = None, reps: int = 1000, level: float = 0.95,
) -> Interval:
    """ROC-AUC of ``score`` for labels ``y`` (n,) with a percentile bootstrap interval
    (whole groups, e.g. forests, resampled when ``groups`` is given); resamples with one
    class only are skipped (the interval NaN when every one has one class, the ROC-AUC NaN
    too when ``y`` itself has one)."""
    from sklearn.metrics import roc_auc_score

    yy, ss = np.asarray(y, int), np.asarray(score, float)
    if len(np.unique(yy)) < 2:
        return Interval(float("nan"), float("nan"), float("nan"), len(yy))
    g = None if groups is None else np.asarray(groups)
    aucs = [roc_auc_score(yy[i], ss[i]) for i in _resample_index(len(yy), g, rng, reps)
            if 0 < yy[i].sum() < len(i)]
    auc = float(roc_auc_score(yy, ss))
    if not aucs:
        return Interval(auc, float("nan"), float("nan"), len(yy))
    a = (1.0 - level) / 2.0
    return Interval(auc, float(np.quantile(aucs, a)), float(np.quantile(aucs, 1 - a)),
                    len(yy))


def paired_difference(
    a: npt.ArrayLike, b: npt.ArrayLike, rng: np.random.Generator,
    groups: npt.ArrayLike | None = None, reps: int = 2000, level: float = 0.95,
) -> Interval:
    """Mean of ``a - b`` over the same items with a bootstrap interval: ``lo > 0`` means
    ``a`` beats ``b`` by more than the interval."""
    x, y = np.asarray(a, float), np.asarray(b, float)
    if x.shape != y.shape:
        raise InvalidParameterError(f"paired samples differ in shape: {x.shape} vs {y.shape}")
    return bootstrap_mean(x - y, rng, groups, reps, level)


def wilson(k: int, n: int, z: float = 1.959964) -> Interval:
    """A proportion ``k / n`` with its Wilson score interval."""
    if n <= 0:
        return Interval(float("nan"), float("nan"), float("nan"), 0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return Interval(p, float(c - h), float(c + h), n)
