"""Binary classification metrics (scikit-learn), as a dict, a table and JSON; calibration."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
from sklearn.calibration import calibration_curve
from sklearn.metrics import (
    average_precision_score,
    brier_score_loss,
    confusion_matrix,
    precision_recall_curve,
    precision_recall_fscore_support,
    roc_auc_score,
)


def binary_metrics(
    y_true: npt.ArrayLike, score: npt.ArrayLike, threshold: float = 0.5
) -> dict[str, Any]:
    """Precision, recall, F1, accuracy, confusion matrix, ROC AUC and PR AUC.

    Args:
        y_true: (n,) 0/1 labels (1 = positive: failure, or abnormal frame).
        score: (n,) scores, higher = more positive (probabilities, or AEAD errors).
        threshold: positive when ``score >= threshold``.

    AUCs are NaN when only one class is present. Precision/recall/F1 are in [0,1]
    (0 where undefined).
    """
    y = np.asarray(y_true).astype(int).ravel()
    s = np.asarray(score, dtype=np.float64).ravel()
    pred = (s >= threshold).astype(int)
    p, r, f, _ = precision_recall_fscore_support(
        y, pred, average="binary", pos_label=1, zero_division=0
    )
    cm = confusion_matrix(y, pred, labels=[0, 1])
    both = len(np.unique(y)) == 2
    return {
        "n": int(len(y)),
        "n_positive": int(y.sum()),
        "threshold": float(threshold),
        "precision": float(p),
        "recall": float(r),
        "f1": float(f),
        "accuracy": float((pred == y).mean()) if len(y) else math.nan,
        "confusion_matrix": cm.tolist(),  # [[tn, fp], [fn, tp]]
        "roc_auc": float(roc_auc_score(y, s)) if both else math.nan,
        "pr_auc": float(average_precision_score(y, s)) if both else math.nan,
    }


def best_f1_threshold(y_true: npt.ArrayLike, score: npt.ArrayLike) -> float:
    """A score threshold that maximizes F1 of ``score >= threshold``, placed between scores.

    One ``sklearn.metrics.precision_recall_curve`` pass (every distinct score is a candidate
    threshold), so it costs a sort, not one metric call per distinct score. F1 values within
    1e-12 of the best count as ties; of the tied candidates the lowest score ``t`` is taken
    (the most recall), and the threshold returned is the midpoint between ``t`` and the next
    lower distinct score. ``score >= threshold`` then classifies every given sample exactly
    as ``score >= t`` does (no score lies in between), but an unseen positive scored just
    below the smallest validation positive is no longer missed: the threshold sits in the
    gap the validation data leaves, not on its edge. When ``t`` is the lowest score there
    is no gap below it and ``t`` is returned. Without positives every threshold scores F1 0
    and the lowest score is returned; without samples, 0.0.
    """
    y = np.asarray(y_true).astype(int).ravel()
    s = np.asarray(score, dtype=np.float64).ravel()
    if len(s) == 0:
        return 0.0
    if not y.any():
        return float(s.min())
    precision, recall, thresholds = precision_recall_curve(y, s)
    p, r = precision[: len(thresholds)], recall[: len(thresholds)]  # the last point has none
    denom = p + r
    f1 = np.divide(2 * p * r, denom, out=np.zeros_like(denom), where=denom > 0)
    best = np.flatnonzero(f1 >= f1.max() - 1e-12)
    t = float(thresholds[best].min())
    below = s[s < t]
    return 0.5 * (t + float(below.max())) if len(below) else t


def calibration(y_true: npt.ArrayLike, prob: npt.ArrayLike, n_bins: int = 10
                ) -> dict[str, Any]:
    """Brier score, expected calibration error and the reliability diagram of probabilities.

    Bins are ``n_bins`` equal-width bins of [0, 1], assigned as
    ``sklearn.calibration.calibration_curve(strategy="uniform")`` assigns them (its
    ``prob_true`` / ``prob_pred`` are the diagram). ECE = sum over non-empty bins of
    (bin count / n) * |observed failure rate - mean predicted probability|.

    Returns:
        ``brier``, ``ece``, ``n_bins`` and ``reliability``: one dict per non-empty bin with
        ``lo``, ``hi`` (bin edges), ``n``, ``mean_prob``, ``failure_rate``.
    """
    y = np.asarray(y_true).astype(int).ravel()
    p = np.clip(np.asarray(prob, dtype=np.float64).ravel(), 0.0, 1.0)
    if len(y) != len(p):
        raise ValueError(f"lengths differ: {len(y)} labels, {len(p)} probabilities")
    if len(y) == 0:
        return {"brier": math.nan, "ece": math.nan, "n_bins": n_bins, "reliability": []}
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    ids = np.searchsorted(edges[1:-1], p)  # calibration_curve's own bin assignment
    counts = np.bincount(ids, minlength=n_bins)
    prob_true, prob_pred = calibration_curve(y, p, n_bins=n_bins, strategy="uniform",
                                             pos_label=1)
    nz = np.flatnonzero(counts)
    w = counts[nz] / len(p)
    return {
        "brier": float(brier_score_loss(y, p, pos_label=1)),
        "ece": float(np.sum(w * np.abs(prob_true - prob_pred))),
        "n_bins": n_bins,
        "reliability": [{"lo": float(edges[b]), "hi": float(edges[b + 1]), "n": int(counts[b]),
                         "mean_prob": float(mp), "failure_rate": float(ft)}
                        for b, mp, ft in zip(nz, prob_pred, prob_true)],
    }


def by_outcome(
    score: npt.ArrayLike,
    outcomes: npt.ArrayLike,
    failure_clean: npt.ArrayLike,
    threshold: float = 0.5,
) -> dict[str, dict[str, float]]:
    """What share of each ground-truth group a predictor flags as failing.

    Groups: every outcome name (``success``: the false-positive rate; a failure outcome:
    its recall), and the failures split by the clean-image counterfactual into
    ``fault-caused`` (the same seed succeeds with the clean image) and ``also-clean`` (it
    fails without the fault too). Each group: ``n`` and ``flagged`` (share with
    ``score >= threshold``).
    """
    s = np.asarray(score, dtype=np.float64).ravel()
    o = np.asarray(outcomes, dtype=object).ravel()
    fc = np.asarray(failure_clean, dtype=bool).ravel()
    if not len(s) == len(o) == len(fc):
        raise ValueError(f"lengths differ: {len(s)} scores, {len(o)} outcomes, {len(fc)} flags")
    flagged = s >= threshold
    groups: dict[str, np.ndarray] = {str(name): o == name for name in dict.fromkeys(o)}
    failed = o != "success"
    if "unknown" not in groups:
        groups["fault-caused"] = failed & ~fc
        groups["also-clean"] = failed & fc
    return {k: {"n": int(m.sum()), "flagged": float(flagged[m].mean()) if m.any() else math.nan}
            for k, m in groups.items()}


def format_table(metrics: dict[str, Any], title: str = "") -> str:
    """A plain-text table of one metrics dict (as from :func:`binary_metrics`)."""
    rows = [(k, metrics[k]) for k in ("n", "n_positive", "threshold", "precision", "recall",
                                       "f1", "accuracy", "roc_auc", "pr_auc") if k in metrics]
    lines = [title] if title else []
    for k, v in rows:
        lines.append(f"  {k:<12} {v:.4f}" if isinstance(v, float) else f"  {k:<12} {v}")
    cm = metrics.get("confusion_matrix")
    if cm is not None:
        lines += ["  confusion     pred 0  pred 1",
                  f"    true 0    {cm[0][0]:>7} {cm[0][1]:>7}",
                  f"    true 1    {cm[1][0]:>7} {cm[1][1]:>7}"]
    groups = metrics.get("by_outcome")
    if groups:
        lines.append("  flagged as failing, by ground truth:")
        lines += [f"    {k:<17} {g['flagged']:>7.1%} of {g['n']}" for k, g in groups.items()
                  if g["n"]]
    return "\n".join(lines)
