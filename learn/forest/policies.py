"""Failure-response policies: which maneuver to fly when perception fails.

Every policy maps a :class:`~learn.forest.data.FailureSet` to a distribution over the four
maneuvers (:meth:`ResponsePolicy.action_probs`, (n, 4)); its expected recovery on a failure
is that distribution dotted with the failure's counterfactual outcomes. Deterministic
policies put all mass on one maneuver.

* :class:`SVMPair` -- the paper's (Sec. IV-C/D): a linear SVM on X+ (frames whose maneuver
  recovered) and one on X- (frames whose maneuver failed), both predicting the maneuver,
  Platt-scaled (scikit-learn ``CalibratedClassifierCV(method="sigmoid")``), choice
  ``argmax p+(y|x) / p-(y|x)`` (Eq. 2).
* :class:`PerManeuver` -- one probabilistic classifier per maneuver on the counterfactual
  labels, P(recovered | x, maneuver), choice = argmax.
* :class:`RandomPolicy` (the paper's baseline), :class:`ConstantPolicy` (the maneuver that
  recovered most training failures), :class:`OraclePolicy` (a maneuver that recovers, read
  from the counterfactual labels: the ceiling no policy can exceed).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np
from sklearn.calibration import CalibratedClassifierCV
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import StratifiedKFold
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import LinearSVC

from f2f.errors import InvalidParameterError
from learn.forest.data import N_ARMS, FailureSet, FrameSet

log = logging.getLogger(__name__)

FrameSource = Literal["maneuver", "trigger"]


class ResponsePolicy(Protocol):
    name: str

    def fit(self, failures: FailureSet, frames: FrameSet | None = None) -> ResponsePolicy: ...

    def action_probs(self, failures: FailureSet) -> np.ndarray: ...


def one_hot(choice: np.ndarray) -> np.ndarray:
    """(n, 4) one-hot rows of (n,) maneuver indices."""
    out = np.zeros((len(choice), N_ARMS))
    out[np.arange(len(choice)), choice] = 1.0
    return out


def expected_recovery(policy: ResponsePolicy, failures: FailureSet) -> np.ndarray:
    """(n,) probability that ``policy``'s maneuver recovers each failure."""
    return np.asarray((policy.action_probs(failures) * failures.recovered).sum(axis=1), float)


class RandomPolicy:
    """A maneuver drawn uniformly (the paper's baseline); evaluated in expectation."""

    name = "random"

    def fit(self, failures: FailureSet, frames: FrameSet | None = None) -> RandomPolicy:
        return self

    def action_probs(self, failures: FailureSet) -> np.ndarray:
        return np.full((len(failures), N_ARMS), 1.0 / N_ARMS)


class ConstantPolicy:
    """Always the same maneuver: given, or (``maneuver=None``) the one that recovered the
    most training failures (ties: the lower index)."""

    def __init__(self, maneuver: int | None = None) -> None:
        self.maneuver = maneuver
        self.name = "best_constant" if maneuver is None else f"constant_{maneuver}"

    def fit(self, failures: FailureSet, frames: FrameSet | None = None) -> ConstantPolicy:
        if self.name == "best_constant":
            self.maneuver = int(np.argmax(failures.recovered.mean(axis=0)))
        return self

    def action_probs(self, failures: FailureSet) -> np.ndarray:
        if self.maneuver is None:
            raise InvalidParameterError("ConstantPolicy: fit() it first (or pass a maneuver)")
        return one_hot(np.full(len(failures), self.maneuver))


class OraclePolicy:
    """A maneuver that recovers, read from the counterfactual labels (first such; none: 0)."""

    name = "oracle"

    def fit(self, failures: FailureSet, frames: FrameSet | None = None) -> OraclePolicy:
        return self

    def action_probs(self, failures: FailureSet) -> np.ndarray:
        return one_hot(np.argmax(failures.recovered, axis=1))


def _classes_with(y: np.ndarray, at_least: int) -> list[int]:
    return [c for c in range(N_ARMS) if int((y == c).sum()) >= at_least]


class _PlattMulticlass:
    """Standardize -> linear SVM over the maneuvers -> Platt scaling, with classes too rare
    to calibrate (< ``cv`` examples) dropped; predict_proba gives (n, 4), absent classes 0."""

    def __init__(self, C: float, cv: int, seed: int) -> None:
        self.C, self.cv, self.seed = C, cv, seed
        self.pipe: Pipeline | None = None
        self.only: int | None = None  # a single class present: all its mass

    def fit(self, X: np.ndarray, y: np.ndarray) -> _PlattMulticlass:
        keep = _classes_with(y, self.cv)
        if not keep:
            raise InvalidParameterError(
                f"too few frames per maneuver to Platt-scale ({self.cv} needed per class); "
                "collect more failures")
        if len(keep) == 1:
            self.only = keep[0]
            return self
        m = np.isin(y, keep)
        svm = LinearSVC(C=self.C, max_iter=20000, random_state=self.seed)
        folds = StratifiedKFold(self.cv, shuffle=True, random_state=self.seed)
        cal = CalibratedClassifierCV(svm, method="sigmoid", cv=folds, ensemble=False)
        self.pipe = make_pipeline(StandardScaler(), cal).fit(X[m], y[m])
        return self

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        out = np.zeros((len(X), N_ARMS))
        if self.only is not None:
            out[:, self.only] = 1.0
            return out
        assert self.pipe is not None
        classes = np.asarray(self.pipe.classes_, int)
        out[:, classes] = self.pipe.predict_proba(X)
        return out


@dataclass
class SVMPair:
    """The paper's two Platt-scaled linear SVMs and the ratio rule (Eq. 2; module doc).

    ``source="maneuver"`` trains on the frames recorded during maneuvers (the paper);
    ``"trigger"`` on each failure's trigger frame, once per maneuver with that maneuver's
    counterfactual outcome. ``executed_only`` keeps only the maneuver the flight executed,
    the information the paper had.
    """

    C: float = 0.01
    source: FrameSource = "maneuver"
    executed_only: bool = False
    floor: float = 1e-3  # p- floor in the ratio
    cv: int = 3
    seed: int = 0
    name: str = "svm_pair"

    def _training(
        self, failures: FailureSet, frames: FrameSet | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """X, maneuver y, recovered r of the training images."""
        if self.source == "maneuver":
            if frames is None or len(frames) == 0:
                raise InvalidParameterError("SVMPair(source='maneuver') needs maneuver frames")
            fs = frames
            if self.executed_only:
                ex = _executed(failures)
                fs = frames.subset(np.flatnonzero(frames.maneuver == ex[frames.failure]))
            return fs.x, fs.maneuver, fs.recovered
        n = len(failures)
        arms = np.tile(np.arange(N_ARMS), n)
        rows = np.repeat(np.arange(n), N_ARMS)
        if self.executed_only:
            ex = _executed(failures)
            sel = arms == ex[rows]
            arms, rows = arms[sel], rows[sel]
        return failures.x[rows], arms, failures.recovered[rows, arms]

    def fit(self, failures: FailureSet, frames: FrameSet | None = None) -> SVMPair:
        X, y, r = self._training(failures, frames)
        self.plus = _PlattMulticlass(self.C, self.cv, self.seed).fit(X[r], y[r])
        self.minus = _PlattMulticlass(self.C, self.cv, self.seed).fit(X[~r], y[~r])
        self.counts = {"plus": int(r.sum()), "minus": int((~r).sum())}
        return self

    def scores(self, x: np.ndarray) -> np.ndarray:
        """(n, 4) p+(y|x) / p-(y|x) (Eq. 2), p- floored at ``floor``."""
        return self.plus.predict_proba(x) / np.maximum(self.minus.predict_proba(x), self.floor)

    def action_probs(self, failures: FailureSet) -> np.ndarray:
        return one_hot(np.argmax(self.scores(failures.x), axis=1))


def _executed(failures: FailureSet) -> np.ndarray:
    if failures.executed is None or (failures.executed < 0).any():
        raise InvalidParameterError("executed_only needs the executed maneuver of every failure")
    return failures.executed


@dataclass
class PerManeuver:
    """One logistic regression per maneuver on the counterfactual outcome,
    P(recovered | x, maneuver); choice = the most probable. ``executed_only`` trains each
    maneuver's classifier on the failures where it was executed (one outcome per failure)."""

    C: float = 0.01
    executed_only: bool = False
    seed: int = 0
    name: str = "per_maneuver"

    def fit(self, failures: FailureSet, frames: FrameSet | None = None) -> PerManeuver:
        self.models: list[Any] = []
        for m in range(N_ARMS):
            rows = np.arange(len(failures))
            if self.executed_only:
                rows = np.flatnonzero(_executed(failures) == m)
            y = failures.recovered[rows, m]
            if len(np.unique(y)) < 2:  # one outcome only: its rate (0 with no data)
                self.models.append(float(y.mean()) if len(y) else 0.0)
                continue
            lr = LogisticRegression(C=self.C, max_iter=5000, random_state=self.seed)
            self.models.append(make_pipeline(StandardScaler(), lr).fit(failures.x[rows], y))
        return self

    def proba(self, x: np.ndarray) -> np.ndarray:
        """(n, 4) P(recovered | x, maneuver)."""
        cols = [np.full(len(x), m) if isinstance(m, float) else m.predict_proba(x)[:, 1]
                for m in self.models]
        return np.stack(cols, axis=1)

    def action_probs(self, failures: FailureSet) -> np.ndarray:
        return one_hot(np.argmax(self.proba(failures.x), axis=1))


def _with_side_x(x: np.ndarray, side: np.ndarray | None, what: str) -> np.ndarray:
    if side is None:
        raise InvalidParameterError(f"WithSide needs the left-right statistics of the {what} "
                                    "(read the failures with learn.forest.response_eval."
                                    "read_failures)")
    return np.hstack([x, side]).astype(np.float32)


@dataclass
class WithSide:
    """``inner`` on the response features with the left-right statistics beside them
    (``FailureSet.side`` / ``FrameSet.side``, :mod:`learn.forest.side`): fc7 is trained
    mirror-invariant, these keep which side of the view is free."""

    inner: Any
    name: str = "with_side"

    @staticmethod
    def _failures(f: FailureSet) -> FailureSet:
        return FailureSet(_with_side_x(f.x, f.side, "failures"), f.recovered, f.group,
                          f.condition, f.executed)

    def fit(self, failures: FailureSet, frames: FrameSet | None = None) -> WithSide:
        fr = None if frames is None else FrameSet(
            _with_side_x(frames.x, frames.side, "frames"), frames.failure, frames.maneuver,
            frames.recovered)
        self.inner.fit(self._failures(failures), fr)
        return self

    def action_probs(self, failures: FailureSet) -> np.ndarray:
        return np.asarray(self.inner.action_probs(self._failures(failures)))


@dataclass
class WithMap:
    """``inner`` on the vehicle's obstacle-map features at the alarm (``FailureSet.map``,
    :mod:`sim.forest.map_features`: which side of the vehicle its own map has free),
    beside the response features (``fc7``) and the left-right image statistics (``side``),
    or with either left out. A maneuver frame carries its failure's map features (the map
    at the alarm: the choice is made there)."""

    inner: Any
    fc7: bool = True
    side: bool = True
    name: str = "with_map"

    def _x(self, x: np.ndarray, side: np.ndarray | None, mp: np.ndarray | None,
           what: str) -> np.ndarray:
        if mp is None:
            raise InvalidParameterError(
                f"WithMap needs the obstacle-map features of the {what} (a failures file "
                "with trigger_map_features, read with learn.forest.response_eval."
                "read_failures)")
        parts = [x] if self.fc7 else []
        if self.side:
            parts.append(_with_side_x(np.zeros((len(mp), 0)), side, what))
        return np.hstack([*parts, mp]).astype(np.float32)

    def _failures(self, f: FailureSet) -> FailureSet:
        return FailureSet(self._x(f.x, f.side, f.map, "failures"), f.recovered, f.group,
                          f.condition, f.executed)

    def fit(self, failures: FailureSet, frames: FrameSet | None = None) -> WithMap:
        fr = None
        if frames is not None:
            mp = None if failures.map is None else failures.map[frames.failure]
            fr = FrameSet(self._x(frames.x, frames.side, mp, "frames"), frames.failure,
                          frames.maneuver, frames.recovered)
        self.inner.fit(self._failures(failures), fr)
        return self

    def action_probs(self, failures: FailureSet) -> np.ndarray:
        return np.asarray(self.inner.action_probs(self._failures(failures)))


def group_cv_select(
    make: Any, grid: Sequence[float], failures: FailureSet, frames: FrameSet | None,
    folds: int = 4,
) -> tuple[float, dict[float, float]]:
    """The value of ``C`` in ``grid`` whose policy ``make(C)`` recovers the most failures
    in forest-grouped cross-validation on the training set only; returns it and the table."""
    groups = np.unique(failures.group)
    k = min(folds, len(groups))
    if k < 2:
        return float(grid[0]), {}
    order = np.random.default_rng(0).permutation(groups)
    fold_of = {g: i % k for i, g in enumerate(order)}
    fid = np.array([fold_of[g] for g in failures.group])
    table: dict[float, float] = {}
    for C in grid:
        hits: list[np.ndarray] = []
        for f in range(k):
            tr, te = np.flatnonzero(fid != f), np.flatnonzero(fid == f)
            fr = frames.of_failures(tr) if frames is not None else None
            try:
                pol = make(C).fit(failures.subset(tr), fr)
            except InvalidParameterError:
                continue
            hits.append(expected_recovery(pol, failures.subset(te)))
        table[float(C)] = float(np.concatenate(hits).mean()) if hits else -1.0
    best = max(table, key=lambda c: (table[c], -c))
    return best, table


def choose(policy: ResponsePolicy, x: np.ndarray, side: np.ndarray | None = None,
           map_features: np.ndarray | None = None) -> np.ndarray:
    """(n,) maneuver indices a deterministic ``policy`` picks for features ``x`` (n, d),
    left-right statistics ``side`` (n, k; needed by :class:`WithSide`) and obstacle-map
    features ``map_features`` (n, 16; needed by :class:`WithMap`) (the flight's use: no
    outcomes are known; the oracle cannot be used this way)."""
    x = np.atleast_2d(np.asarray(x, float))
    n = len(x)
    fs = FailureSet(x, np.zeros((n, N_ARMS), bool), np.zeros(n, np.int64),
                    np.array([""] * n, object), None,
                    None if side is None else np.atleast_2d(np.asarray(side, float)),
                    None if map_features is None
                    else np.atleast_2d(np.asarray(map_features, float)))
    return np.asarray(np.argmax(policy.action_probs(fs), axis=1), np.int64)
