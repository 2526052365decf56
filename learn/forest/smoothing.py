"""Causal temporal filtering of a per-frame failure score (spatio-temporal introspection).

The trajectory-labelling label judges the planner's arcs over about a second of flight, so
one frame's score is a noisy view of it. :class:`SmoothedScore` is a linear SVM's per-frame
decision averaged over the last ``window`` frames of the same flight segment (the frame
itself and its predecessors, never a later one), Platt-scaled and thresholded on
calibration frames; the window is chosen on calibration forests (:meth:`SmoothedScore.fit`)
from a fixed grid, so held-out frames choose nothing. :class:`CausalMean` is the online
form (push one decision per frame).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from f2f.errors import InvalidParameterError
from learn.forest.introspection import LinearScore

WINDOWS = (1, 2, 4, 8, 16, 24, 32, 48, 64)  # candidate windows [frames at 16 fps]


def causal_mean(values: npt.ArrayLike, prev: npt.ArrayLike, window: int) -> np.ndarray:
    """(N,) mean of ``values`` (N,) over each row and its up to ``window - 1`` predecessors
    in its segment (``prev`` (N,): the row before, or the row itself at a segment start, as
    in :class:`learn.forest.introspection.Frames`). Reads no later row."""
    if window < 1:
        raise InvalidParameterError(f"the smoothing window must be >= 1 frame, got {window}")
    v = np.asarray(values, np.float64)
    p = np.asarray(prev, np.int64)
    if v.shape != p.shape:
        raise InvalidParameterError(f"values {v.shape} and prev {p.shape} differ in shape")
    total, count = v.copy(), np.ones(len(v))
    j = np.arange(len(v))
    for _ in range(window - 1):
        nxt = p[j]
        moved = nxt != j  # a segment start has no predecessor: the sum stops there
        j = nxt
        total += np.where(moved, v[j], 0.0)
        count += moved
    return total / count


class CausalMean:
    """:func:`causal_mean` one frame at a time: ``push(value)`` returns the mean of the
    last ``window`` values since the last ``reset()`` (a segment start)."""

    def __init__(self, window: int) -> None:
        if window < 1:
            raise InvalidParameterError(f"the smoothing window must be >= 1 frame, got {window}")
        self.buf: deque[float] = deque(maxlen=window)

    def reset(self) -> None:
        self.buf.clear()

    def push(self, value: float) -> float:
        self.buf.append(float(value))
        return float(np.mean(self.buf))


@dataclass
class SmoothedScore:
    """A per-frame linear SVM (``svm``: its ``w``, ``b``), its decision averaged causally
    over ``window`` frames, Platt-scaled ``sigmoid(a * mean + c)``; ``threshold`` is the
    alarm level on that score. ``selection`` holds the calibration ROC-AUC of every
    candidate window (the record of the choice)."""

    svm: LinearScore
    window: int
    a: float
    c: float
    threshold: float = 0.5
    selection: dict[int, float] = field(default_factory=dict)

    def decision(self, features: np.ndarray) -> np.ndarray:
        return np.asarray(features, np.float64) @ self.svm.w + self.svm.b

    def __call__(self, features: np.ndarray, prev: npt.ArrayLike) -> np.ndarray:
        """Failure scores (N,) of time-ordered frames' features (N, d) with ``prev`` (N,)."""
        return self.platt(causal_mean(self.decision(features), prev, self.window))

    def platt(self, smoothed: np.ndarray) -> np.ndarray:
        z = self.a * np.asarray(smoothed, np.float64) + self.c
        return 1.0 / (1.0 + np.exp(-np.clip(z, -50, 50)))

    @staticmethod
    def fit(x_svm: np.ndarray, y_svm: np.ndarray, x_cal: np.ndarray, y_cal: np.ndarray,
            prev_cal: npt.ArrayLike, windows: Sequence[int] = WINDOWS, C: float = 0.01,
            seed: int = 0) -> SmoothedScore:
        """The SVM on (x_svm, y_svm) (:meth:`LinearScore.fit`), then :meth:`calibrate` on
        the calibration frames (time-ordered, ``prev_cal``; frames the SVM did not see)."""
        svm = LinearScore.fit(x_svm, y_svm, x_cal, y_cal, C=C, seed=seed)
        return SmoothedScore.calibrate(svm, x_cal, y_cal, prev_cal, windows)

    @staticmethod
    def calibrate(svm: LinearScore, x_cal: np.ndarray, y_cal: np.ndarray,
                  prev_cal: npt.ArrayLike, windows: Sequence[int] = WINDOWS) -> SmoothedScore:
        """For a fitted per-frame ``svm``, on the calibration frames (time-ordered,
        ``prev_cal``): the window of ``windows`` with the highest ROC-AUC of the smoothed
        decision (ties: the shortest), then Platt's sigmoid and the best-F1 threshold of the
        smoothed decision there."""
        from sklearn.linear_model import LogisticRegression
        from sklearn.metrics import roc_auc_score

        from learn.metrics import best_f1_threshold

        if not windows:
            raise InvalidParameterError("no candidate smoothing windows given")
        dec = np.asarray(x_cal, np.float64) @ svm.w + svm.b
        yc = np.asarray(y_cal).astype(int)
        sel = {int(k): float(roc_auc_score(yc, causal_mean(dec, prev_cal, int(k))))
               for k in windows}
        best = max(sel.values())
        k = min(w for w, auc in sel.items() if auc >= best - 1e-12)
        m = causal_mean(dec, prev_cal, k)[:, None]
        platt = LogisticRegression(C=1e4, max_iter=1000).fit(m, yc)
        sc = SmoothedScore(svm, k, float(platt.coef_[0, 0]), float(platt.intercept_[0]),
                           selection=sel)
        sc.threshold = float(best_f1_threshold(yc, sc.platt(m[:, 0])))
        return sc

    def to_dict(self) -> dict[str, Any]:
        return {"svm": self.svm.to_dict(), "window": self.window, "a": self.a, "c": self.c,
                "threshold": self.threshold,
                "selection": {str(k): v for k, v in self.selection.items()}}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> SmoothedScore:
        return SmoothedScore(LinearScore.from_dict(d["svm"]), int(d["window"]), float(d["a"]),
                             float(d["c"]), float(d["threshold"]),
                             {int(k): float(v) for k, v in d.get("selection", {}).items()})
