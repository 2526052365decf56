"""Contextual bandits for failure response: learn online from one outcome per failure.

The paper's conclusion proposes it: only the executed maneuver's outcome is observed, so
choosing a maneuver is a contextual bandit, not supervised learning. Two standard linear
bandits with disjoint arms (one ridge regression of the reward on the context per maneuver):

* :class:`LinUCB` (Li et al., 2010): pick ``argmax theta_a . x + alpha * sqrt(x A_a^-1 x)``;
* :class:`LinearThompson` (Agrawal & Goyal, 2013): sample ``theta_a ~ N(theta_hat_a,
  v^2 A_a^-1)`` and pick the best sampled arm.

:func:`run_online` feeds a stream of failures (contexts and counterfactual outcomes) to a
bandit, which sees only the outcome of the arm it pulled, and records its cumulative regret
against the oracle (a recovering maneuver whenever one exists) and against the best
constant maneuver in hindsight. The context is the trigger frame's features mapped by a
fixed :class:`ContextMap` (standardize, PCA, bias) fitted without labels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from sklearn.decomposition import PCA
from sklearn.preprocessing import StandardScaler

from f2f.errors import InvalidParameterError


class Bandit(Protocol):
    name: str

    def choose(self, x: np.ndarray) -> int: ...

    def update(self, x: np.ndarray, arm: int, reward: float) -> None: ...


class _Ridge:
    """Per-arm ridge statistics: A^-1 (Sherman-Morrison updates) and b."""

    def __init__(self, n_arms: int, dim: int, lam: float) -> None:
        if n_arms < 2 or dim < 1 or lam <= 0:
            raise InvalidParameterError("a bandit needs >= 2 arms, dim >= 1 and lam > 0")
        self.A_inv = np.stack([np.eye(dim) / lam for _ in range(n_arms)])  # (k, d, d)
        self.b = np.zeros((n_arms, dim))
        self.n_arms, self.dim = n_arms, dim

    def theta(self) -> np.ndarray:
        return np.einsum("kij,kj->ki", self.A_inv, self.b)  # (k, d)

    def update(self, x: np.ndarray, arm: int, reward: float) -> None:
        Ai = self.A_inv[arm]
        Ax = Ai @ x
        self.A_inv[arm] = Ai - np.outer(Ax, Ax) / (1.0 + float(x @ Ax))
        self.b[arm] += reward * x


class LinUCB(_Ridge):
    """Disjoint LinUCB (module doc); ties broken by the lowest arm index."""

    def __init__(self, n_arms: int, dim: int, alpha: float = 0.5, lam: float = 1.0) -> None:
        super().__init__(n_arms, dim, lam)
        self.alpha = alpha
        self.name = "linucb"

    def choose(self, x: np.ndarray) -> int:
        mean = self.theta() @ x
        width = np.sqrt(np.maximum(np.einsum("i,kij,j->k", x, self.A_inv, x), 0.0))
        return int(np.argmax(mean + self.alpha * width))


class LinearThompson(_Ridge):
    """Linear Thompson sampling with a Gaussian posterior of scale ``v`` (module doc)."""

    def __init__(self, n_arms: int, dim: int, rng: np.random.Generator, v: float = 0.3,
                 lam: float = 1.0) -> None:
        super().__init__(n_arms, dim, lam)
        self.rng, self.v = rng, v
        self.name = "thompson"

    def choose(self, x: np.ndarray) -> int:
        th = self.theta()
        vals = np.empty(self.n_arms)
        for a in range(self.n_arms):
            cov = self.v**2 * (self.A_inv[a] + self.A_inv[a].T) / 2.0
            # x . theta_a ~ N(x . theta_hat_a, x' cov x): sample the scalar directly.
            sd = float(np.sqrt(max(x @ cov @ x, 0.0)))
            vals[a] = float(x @ th[a]) + sd * self.rng.standard_normal()
        return int(np.argmax(vals))


@dataclass
class ContextMap:
    """Trigger features (n, d) -> bandit contexts (n, k + 1): standardize, PCA to ``k``
    components scaled to unit variance, then a constant 1 (the per-arm bias)."""

    k: int = 16

    def fit(self, x: np.ndarray) -> ContextMap:
        self.scaler = StandardScaler().fit(x)
        k = max(1, min(self.k, x.shape[1], len(x) - 1))
        self.pca = PCA(k, whiten=True, random_state=0).fit(self.scaler.transform(x))
        return self

    def __call__(self, x: np.ndarray) -> np.ndarray:
        z = self.pca.transform(self.scaler.transform(x))
        z = np.clip(z, -5.0, 5.0) / np.sqrt(z.shape[1])  # bounded contexts, |z| ~ 1
        return np.concatenate([z, np.ones((len(z), 1))], axis=1)

    @property
    def dim(self) -> int:
        return int(self.pca.n_components_) + 1


class OnlineRun(NamedTuple):
    arms: np.ndarray  # (T,) arm pulled at each step
    reward: np.ndarray  # (T,) observed outcome (1 recovered)
    regret_oracle: np.ndarray  # (T,) cumulative regret vs. the per-step best arm
    regret_constant: np.ndarray  # (T,) cumulative regret vs. the best constant arm in hindsight


def run_online(
    bandit: Bandit, contexts: np.ndarray, rewards: np.ndarray, expected: np.ndarray | None = None
) -> OnlineRun:
    """Feed ``contexts`` (T, k) in order; at each step the bandit pulls an arm and observes
    ``rewards[t, arm]`` only (rewards (T, arms): outcomes, 1 recovered). Regret is counted
    on ``expected`` (T, arms) when given (the pseudo-regret of a synthetic problem whose
    reward probabilities are known), else on the outcomes themselves."""
    R = np.asarray(rewards, float)
    E = R if expected is None else np.asarray(expected, float)
    if len(contexts) != len(R) or E.shape != R.shape:
        raise InvalidParameterError(
            f"{len(contexts)} contexts, {R.shape} rewards, {E.shape} expected: must agree")
    arms = np.empty(len(R), np.int64)
    for t, x in enumerate(contexts):
        a = bandit.choose(x)
        arms[t] = a
        bandit.update(x, a, float(R[t, a]))
    rows = np.arange(len(R))
    got = E[rows, arms]
    best_const = int(np.argmax(E.sum(axis=0)))
    return OnlineRun(arms, R[rows, arms], np.cumsum(E.max(axis=1) - got),
                     np.cumsum(E[:, best_const] - got))


def regret_exponent(cumulative: np.ndarray, start: int = 0) -> float:
    """Slope of log regret vs. log t over t > ``start`` (1: linear, 0.5: sqrt(T))."""
    t = np.arange(1, len(cumulative) + 1)
    m = (t > start) & (cumulative > 0)
    if m.sum() < 2:
        return 0.0
    return float(np.polyfit(np.log(t[m]), np.log(cumulative[m]), 1)[0])
