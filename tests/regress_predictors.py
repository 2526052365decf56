"""User predictors for the regress tests (``regress_predictors:NAME`` on the command line).

Each takes a batch (a dict of stacked dataset columns) and returns failure probabilities.
``pick_place`` is a real rule for the naive_rgb blur failures (the cylinder's blob stands in
for the wiped cube, so pick and place points nearly coincide: docs/NOTES); ``pick_place_worse``
is the same rule with its threshold mis-set, a predictor made worse.
"""

from __future__ import annotations

import numpy as np


def _rule(batch: dict[str, np.ndarray], threshold_px: float) -> np.ndarray:
    d = np.linalg.norm(batch["pick_px"].astype(np.float64) - batch["place_px"], axis=1)
    p = 1.0 / (1.0 + np.exp((d - threshold_px) / 8.0))
    return np.where(np.isfinite(d), p, 1.0)  # no pick or place point: no plan, a failure


def pick_place(batch: dict[str, np.ndarray]) -> np.ndarray:
    return _rule(batch, 60.0)


def pick_place_worse(batch: dict[str, np.ndarray]) -> np.ndarray:
    return _rule(batch, 12.0)


def wrong_shape(batch: dict[str, np.ndarray]) -> np.ndarray:
    return np.zeros(len(batch["seed"]) + 1)
