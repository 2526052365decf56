"""Binary classification metrics (scikit-learn), as a dict, a table and JSON."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
from sklearn.metrics import (
    average_precision_score,
    confusion_matrix,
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
    """The score threshold that maximizes F1 (ties: the lowest such threshold)."""
    y = np.asarray(y_true).astype(int).ravel()
    s = np.asarray(score, dtype=np.float64).ravel()
    best_t, best_f = float(np.max(s)) if len(s) else 0.0, -1.0
    for t in np.unique(s):
        f = precision_recall_fscore_support(
            y, (s >= t).astype(int), average="binary", zero_division=0
        )[2]
        if f > best_f:
            best_f, best_t = float(f), float(t)
    return best_t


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
