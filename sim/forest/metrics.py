"""Distance between interventions, with runs that end without one counted as censored.

Each run (one forest) contributes the distance it flew, ``d_i``, and its number of
interventions, ``n_i``; the last stretch of every run (from its last intervention, or its
start, to the end of the route) ended without an intervention: it is *censored*, its
distance counts but no event. Assuming interventions arrive at a constant rate per metre
(exponential distances between them), the maximum-likelihood estimate of the mean distance
between interventions is the ratio estimator

    m = sum(d_i) / sum(n_i)

(the first version divided each run's distance by ``max(n_i, 1)``, scoring a clean run as if
it had ended in an intervention). Uncertainty, two ways, both reported:

* ``ci_bootstrap``: percentile bootstrap over forests (forests resampled with replacement,
  the ratio recomputed; a resample without interventions gives inf), the spread between
  forests included;
* ``ci_poisson``: the exact interval of an exponential mean under time censoring,
  ``[2D / chi2(0.975; 2N + 2), 2D / chi2(0.025; 2N)]`` (N = 0: lower bound only),
  which assumes one rate for every forest.

With no intervention at all, ``mean`` is inf and the lower bounds carry the information.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np


class DistanceEstimate(NamedTuple):
    mean: float  # sum(d) / sum(n) [m] (inf with no interventions)
    ci_bootstrap: tuple[float, float]  # 95 % percentile bootstrap over forests [m]
    ci_poisson: tuple[float, float]  # 95 % exact exponential interval [m]
    distance: float  # total [m]
    interventions: int
    runs: int
    censored_runs: int  # runs that ended without an intervention


def distance_between_interventions(
    distances: Sequence[float],
    interventions: Sequence[int],
    n_boot: int = 10000,
    seed: int = 0,
) -> DistanceEstimate:
    from scipy.stats import chi2

    d = np.asarray(distances, float)
    n = np.asarray(interventions, int)
    if d.shape != n.shape or len(d) == 0:
        raise ValueError("distances and interventions: one entry per run, at least one run")
    D, N = float(d.sum()), int(n.sum())
    mean = D / N if N else math.inf
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(d), size=(n_boot, len(d)))
    bd, bn = d[idx].sum(axis=1), n[idx].sum(axis=1)
    with np.errstate(divide="ignore"):
        ratios = np.where(bn > 0, bd / np.maximum(bn, 1), np.inf)
    ratios = np.sort(ratios)  # inf sorts last; np.percentile would interpolate inf into nan
    boot = (float(ratios[int(0.025 * (n_boot - 1))]), float(ratios[int(0.975 * (n_boot - 1))]))
    lo = 2 * D / chi2.ppf(0.975, 2 * N + 2)
    hi = 2 * D / chi2.ppf(0.025, 2 * N) if N else math.inf
    return DistanceEstimate(mean, boot, (float(lo), float(hi)), D, N, len(d),
                            int((n == 0).sum()))
