"""Statistics of the regression checks: binomial intervals, one-sided exact two-sample tests,
and the exact false-alarm rate of each test at a suite's sample sizes.

A failure-rate check asks one question: *did the failure rate go up?* (one-sided; a drop is
reported, never failed). Two exact tests answer it:

- **paired** (the same seeds in baseline and run, the default): McNemar's exact test on the
  seeds whose outcome changed. Under "the change is neutral" each changed seed is equally
  likely to have turned failure->success as success->failure, so the number that got worse is
  ``Binomial(changed, 1/2)``; the p-value is its upper tail. Seeds fix every layout, so a
  neutral change touches few seeds and a harmful one shows as one-way flips: far more power
  than comparing two rates.
- **unpaired** (different seeds, or correlated frames): Fisher's exact test, one-sided.

Both are exact and conservative: at level ``alpha`` the chance of an alarm under the null is
at most ``alpha`` whatever the true rate. :func:`paired_size` and :func:`unpaired_size` compute
that chance exactly (the test's *size*) at given sample sizes by enumerating every outcome;
it is what docs/regress.md states as each check's false-alarm rate.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from scipy import stats


class Interval(NamedTuple):
    lo: float
    hi: float


def wilson(k: int, n: int, level: float = 0.95) -> Interval:
    """Wilson score interval of ``k`` failures in ``n`` trials (``(nan, nan)`` when n == 0)."""
    if n <= 0:
        return Interval(math.nan, math.nan)
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return Interval(float(ci.low), float(ci.high))


def paired_p(worse: int, better: int) -> float:
    """One-sided McNemar exact p-value: ``worse`` seeds turned success->failure, ``better``
    failure->success. 1.0 when nothing changed."""
    d = int(worse) + int(better)
    if d == 0:
        return 1.0
    return float(stats.binom.sf(int(worse) - 1, d, 0.5))


def unpaired_p(k0: int, n0: int, k1: int, n1: int) -> float:
    """One-sided Fisher exact p-value that the rate ``k1/n1`` is above ``k0/n0``."""
    if n0 <= 0 or n1 <= 0:
        return 1.0
    # Given the total K = k0 + k1, k1 ~ Hypergeom(N = n0 + n1, K, n1) under the null.
    return float(stats.hypergeom.sf(int(k1) - 1, int(n0 + n1), int(k0 + k1), int(n1)))


@functools.lru_cache(maxsize=256)
def paired_size(n: int, alpha: float) -> float:
    """Exact worst-case false-alarm rate of the paired test at level ``alpha`` for ``n`` seeds:
    the largest, over any number of changed seeds d <= n, of P(alarm | d) under the null."""
    worst = 0.0
    for d in range(1, int(n) + 1):
        tail = stats.binom.sf(np.arange(-1, d), d, 0.5)  # tail[c] = P(X >= c), c = 0..d
        ok = np.flatnonzero(tail <= alpha)
        if len(ok):
            worst = max(worst, float(tail[ok[0]]))
    return worst


@functools.lru_cache(maxsize=256)
def unpaired_size(n0: int, n1: int, alpha: float, grid: int = 199) -> float:
    """Exact false-alarm rate of the unpaired test at level ``alpha``: the largest, over a grid
    of true rates p in (0, 1), of P(alarm) when baseline and run both fail at rate p."""
    k0 = np.arange(n0 + 1)[:, None]
    k1 = np.arange(n1 + 1)[None, :]
    pv = stats.hypergeom.sf(k1 - 1, n0 + n1, k0 + k1, n1)
    reject = pv <= alpha  # (n0+1, n1+1)
    worst = 0.0
    for p in np.linspace(0.0, 1.0, grid + 2)[1:-1]:
        w = np.outer(stats.binom.pmf(np.arange(n0 + 1), n0, p),
                     stats.binom.pmf(np.arange(n1 + 1), n1, p))
        worst = max(worst, float(w[reject].sum()))
    return worst


def lag1_autocorrelation(series: list[list[int]]) -> float:
    """Lag-1 autocorrelation of 0/1 label sequences, pooled over sequences (0 when undefined)."""
    num = den = 0.0
    xs = [np.asarray(s, dtype=np.float64) for s in series if len(s) >= 2]
    if not xs:
        return 0.0
    mean = float(np.concatenate(xs).mean())
    for x in xs:
        c = x - mean
        num += float(np.dot(c[:-1], c[1:]))
        den += float(np.dot(c, c))
    return num / den if den > 0 else 0.0


def effective_n(n: int, rho: float) -> float:
    """Sample size of ``n`` correlated 0/1 labels (an AR(1)-like sequence with lag-1
    correlation ``rho``) as independent trials: ``n (1 - rho) / (1 + rho)``, rho in [0, 0.95]."""
    r = min(max(float(rho), 0.0), 0.95)
    return n * (1.0 - r) / (1.0 + r)
