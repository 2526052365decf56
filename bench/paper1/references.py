"""Reference rows: how much of a dataset's failures a trivial cue already explains.

Each rule maps a sample's recorded columns (never its label) to a score, higher = more
likely to fail; the benchmark fits the rule's threshold on each fold's train + validation
rows (best F1, ``learn.metrics.best_f1_threshold``) and applies it to that fold's test
rows, so a rule is evaluated on the same items, with the same statistics, as the models.

- ``severity``: the fault parameter alone (blur K, noise sigma, motion streak length L),
  one threshold per fault type (the Combination has two);
- ``empty_plan``: no planned waypoints;
- ``pick_place_px``: the planned pick and place points close together in the image (a
  wiped cube whose cylinder's blob stands in for it; missing points count as closest).

Rules another module provides are added by :func:`rule_scores` when present
(``bench.reference_rules``: target blob count, missing detection, geometric oracle).
"""

from __future__ import annotations

import importlib
import json
import logging
from collections.abc import Callable, Sequence
from pathlib import Path

import h5py
import numpy as np

from datagen import layout as L
from datagen.errors import DatasetError
from learn.metrics import best_f1_threshold

log = logging.getLogger(__name__)

SEVERITY_PARAM = {"blur": "k", "gaussian_noise": "sigma",  # fault -> its severity parameter
                  "motion_blur": "length"}
LABELS = {"severity": "severity only", "empty_plan": "empty plan",
          "pick_place_px": "pick-place distance", "blob_count": "target blob count",
          "missing": "missing detection / empty plan", "oracle": "geometric oracle"}


class Columns:
    """The columns the rules read, from one or several files (rows concatenated); a column
    a file lacks is None, and the rules that need it are skipped."""

    def __init__(self, paths: Sequence[str | Path]) -> None:
        parts: dict[str, list[np.ndarray]] = {k: [] for k in
                                              ("fault_type", "param", "wlen", "pick", "place")}
        for path in paths:
            try:
                with h5py.File(path, "r") as f:
                    g = f[L.SAMPLES]
                    types = np.asarray(g[L.FAULT_TYPE].asstr()[:], dtype=object)
                    parts["fault_type"].append(types)
                    parts["wlen"].append(np.asarray(g[L.WAYPOINTS_LEN][:]))
                    if L.FAULT_PARAMS in g:
                        parts["param"].append(np.asarray([
                            float(json.loads(p).get(SEVERITY_PARAM.get(t, ""), np.nan))
                            for t, p in zip(types, g[L.FAULT_PARAMS].asstr()[:])]))
                    for key, col in (("pick", L.PICK_PX), ("place", L.PLACE_PX)):
                        if col in g:
                            parts[key].append(np.asarray(g[col][:], dtype=np.float64))
            except (OSError, KeyError) as e:
                raise DatasetError(f"{path}: cannot read the reference rules' columns ({e}); "
                                   "check it with `f2f validate`") from None
        full = (lambda k: np.concatenate(parts[k]) if len(parts[k]) == len(paths)  # noqa: E731
                else None)
        self.fault_type = np.concatenate(parts["fault_type"])
        self.waypoints_len = np.concatenate(parts["wlen"])
        self.param, self.pick_px, self.place_px = full("param"), full("pick"), full("place")


def severity(c: Columns) -> np.ndarray | None:
    if c.param is None:
        return None
    return np.nan_to_num(c.param, nan=-1e9)  # no fault: the least severe


def empty_plan(c: Columns) -> np.ndarray:
    return (c.waypoints_len == 0).astype(np.float64)


def pick_place_px(c: Columns) -> np.ndarray | None:
    if c.pick_px is None or c.place_px is None:
        return None
    d = np.linalg.norm(c.pick_px - c.place_px, axis=1)
    return -np.nan_to_num(d, nan=0.0)  # a missing point: as close as can be


RULES: dict[str, Callable[[Columns], np.ndarray | None]] = {
    "severity": severity, "empty_plan": empty_plan, "pick_place_px": pick_place_px}
STRATIFIED = {"severity"}  # one threshold per fault type


def rule_scores(paths: Sequence[str | Path]) -> dict[str, np.ndarray]:
    """Rule -> (n,) score per dataset row of ``paths`` (rows concatenated)."""
    cols = Columns(paths)
    out: dict[str, np.ndarray] = {}
    for name, fn in RULES.items():
        score = fn(cols)
        if score is None:
            log.info("reference rule %s skipped: the data lacks its columns", name)
        else:
            out[name] = score
    try:
        extra = importlib.import_module("bench.reference_rules")
    except ImportError:
        extra = None
    more = getattr(extra, "rule_scores", None) if extra is not None else None
    if callable(more):
        for name, s in more(paths).items():
            out[name] = np.asarray(s, dtype=np.float64)
    return out


def strata(paths: Sequence[str | Path]) -> np.ndarray:
    """(n,) the fault type of every row (the strata of stratified rules)."""
    return Columns(paths).fault_type


def fit_and_shift(score: np.ndarray, label: np.ndarray, fit_idx: np.ndarray,
                  groups: np.ndarray | None = None) -> np.ndarray:
    """``score`` minus the F1-best threshold fitted on ``fit_idx`` (per group when given),
    so "fails" is ``shifted >= 0`` for every row."""
    s = np.asarray(score, dtype=np.float64)
    out = np.empty_like(s)
    g = np.zeros(len(s), dtype=object) if groups is None else np.asarray(groups, dtype=object)
    for key in dict.fromkeys(g):
        rows = g == key
        fit = fit_idx[rows[fit_idx]]
        # A group absent from the fitting rows is never flagged.
        thr = best_f1_threshold(label[fit], s[fit]) if len(fit) else float(s.max()) + 1.0
        out[rows] = s[rows] - thr
    return out
