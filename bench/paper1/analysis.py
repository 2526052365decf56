"""From per-run predictions to the benchmark's numbers: pooled test items, CIs, paired tests.

Every model of one dataset is trained on the same folds of one stratified k-fold split, so
the test items of the folds that ran are disjoint and every model predicts every pooled
item once per initialisation seed. On those shared items:

- each model's precision, recall, F1, accuracy, ROC AUC, PR AUC, Brier score and ECE, as
  the mean over init seeds, with a 95 % bootstrap CI (``learn.stats.bootstrap``: the items
  resampled once for all models, each model's seeds resampled too);
- F1 at p = 0.5 (the paper's rule) and at the threshold each run chose on its own
  validation split (``learn.metrics.best_f1_threshold``);
- for every pair, the paired bootstrap CI and p-value of the F1 difference and McNemar's
  exact test on the majority prediction over seeds; Holm's adjustment over the pairs of the
  dataset; a significance-aware ranking (``learn.stats.significance_ranking``);
- reference rows (``bench.paper1.references``) on the same items, in the same tests;
- per-outcome recall and fault-caused vs clean-caused recall, confusion matrices and the
  reliability diagram.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import combinations
from typing import Any

import numpy as np

from f2f.errors import InvalidParameterError
from learn.metrics import calibration
from learn.stats import (
    bootstrap,
    holm,
    majority,
    mcnemar,
    paired_difference,
    percentile_ci,
    significance_ranking,
)

RULES: tuple[str, ...] = ("p0.5", "val")  # decision thresholds: 0.5, validation-chosen
RULE_LABEL = {"p0.5": "p >= 0.5", "val": "validation threshold"}
ALPHA = 0.05  # significance level of the pairwise tests (Holm-adjusted)


@dataclass(frozen=True)
class Run:
    """One trained model's predictions on one fold (a run directory's predictions.npz)."""

    model: str
    fold: int
    seed: int
    val_index: np.ndarray  # (m,) rows of the dataset
    val_label: np.ndarray  # (m,) 0/1
    val_score: np.ndarray  # (m,) failure probability (or a reference rule's score)
    test_index: np.ndarray  # (k,)
    test_label: np.ndarray  # (k,)
    test_score: np.ndarray  # (k,)
    val_threshold: float  # chosen on validation (F1-best)
    is_probability: bool = True


@dataclass
class Pooled:
    """One model's predictions on the pooled test items, one row per init seed."""

    name: str
    index: np.ndarray  # (n,) dataset rows, the same order for every model of a dataset
    label: np.ndarray  # (n,) bool
    score: np.ndarray  # (R, n)
    preds: dict[str, np.ndarray]  # rule -> (R, n) bool
    thresholds: dict[str, np.ndarray]  # rule -> (R, F) thresholds per seed and fold
    seeds: tuple[int, ...]
    folds: tuple[int, ...]
    is_probability: bool = True
    reference: bool = False
    extra: dict[str, Any] = field(default_factory=dict)


def pool(name: str, runs: Sequence[Run], reference: bool = False) -> Pooled:
    """The runs of one model on one dataset as :class:`Pooled` (folds concatenated in fold
    order, then sorted by dataset row).

    Raises:
        InvalidParameterError: the seeds did not run the same folds, or folds overlap.
    """
    if not runs:
        raise InvalidParameterError(f"{name}: no runs to pool")
    seeds = tuple(sorted({r.seed for r in runs}))
    folds = tuple(sorted({r.fold for r in runs}))
    by = {(r.seed, r.fold): r for r in runs}
    missing = [(s, f) for s in seeds for f in folds if (s, f) not in by]
    if missing:
        raise InvalidParameterError(f"{name}: runs missing for (seed, fold) {missing}; "
                                    "rerun the benchmark to complete them")
    idx = np.concatenate([by[(seeds[0], f)].test_index for f in folds])
    if len(np.unique(idx)) != len(idx):
        raise InvalidParameterError(f"{name}: test folds overlap; folds must be disjoint")
    order = np.argsort(idx, kind="stable")
    label = np.concatenate([by[(seeds[0], f)].test_label for f in folds]).astype(bool)[order]
    scores, p05, pval, thr = [], [], [], []
    for s in seeds:
        if not np.array_equal(np.concatenate([by[(s, f)].test_index for f in folds]),
                              idx):
            raise InvalidParameterError(f"{name}: seed {s} tested other items than seed "
                                        f"{seeds[0]}")
        sc = np.concatenate([by[(s, f)].test_score for f in folds])[order]
        tv = np.concatenate([np.full(len(by[(s, f)].test_index), by[(s, f)].val_threshold)
                             for f in folds])[order]
        scores.append(sc)
        p05.append(sc >= 0.5)
        pval.append(sc >= tv)
        thr.append([by[(s, f)].val_threshold for f in folds])
    prob = runs[0].is_probability
    preds = {"val": np.stack(pval)}
    thresholds = {"val": np.asarray(thr)}
    if prob:
        preds["p0.5"] = np.stack(p05)
        thresholds["p0.5"] = np.full((len(seeds), len(folds)), 0.5)
    else:  # a reference rule has one decision rule, its fitted threshold, in both columns
        preds["p0.5"], thresholds["p0.5"] = preds["val"], thresholds["val"]
    return Pooled(name, idx[order], label, np.stack(scores), preds, thresholds, seeds, folds,
                  prob, reference)


def _shares(flagged: np.ndarray, groups: Mapping[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """Per group: n, the share flagged (mean over seeds) and a 95 % Wilson interval."""
    from bench.table1 import wilson

    out: dict[str, dict[str, Any]] = {}
    for g, m in groups.items():
        n = int(m.sum())
        if not n:
            continue
        share = float(flagged[:, m].mean())
        lo, hi = wilson(int(round(share * n)), n)
        out[g] = {"n": n, "flagged": share, "ci": [lo, hi]}
    return out


def outcome_groups(outcomes: np.ndarray, failure_clean: np.ndarray) -> dict[str, np.ndarray]:
    """Boolean masks of the ground-truth groups: each outcome, and the failures split into
    fault-caused (the clean image succeeds on the same seed) and clean-caused (it fails
    without the fault too)."""
    o = np.asarray(outcomes, dtype=object)
    fc = np.asarray(failure_clean, dtype=bool)
    groups = {str(k): o == k for k in dict.fromkeys(o)}
    failed = o != "success"
    groups["fault-caused"] = failed & ~fc
    groups["clean-caused"] = failed & fc
    return groups


def _fmt_ci(point: float, ci: tuple[float, float]) -> dict[str, Any]:
    return {"mean": point, "ci": [ci[0], ci[1]]}


def analyse_dataset(  # noqa: PLR0912, PLR0915
    name: str,
    pooled: Mapping[str, Pooled],
    outcomes: np.ndarray,
    failure_clean: np.ndarray,
    n_resamples: int = 2000,
    seed: int = 0,
    n_bins: int = 10,
) -> dict[str, Any]:
    """Every number of one dataset's Table II/III rows, pairs and ranking (JSON-able).

    ``outcomes`` / ``failure_clean``: per dataset row (indexed by ``Pooled.index``).
    """
    names = list(pooled)
    if not names:
        raise InvalidParameterError(f"{name}: nothing to analyse")
    first = pooled[names[0]]
    for k in names[1:]:
        if not np.array_equal(pooled[k].index, first.index):
            raise InvalidParameterError(f"{name}: {k} was tested on other items than "
                                        f"{names[0]}; every model needs the same folds")
    y = first.label
    groups = outcome_groups(np.asarray(outcomes)[first.index],
                            np.asarray(failure_clean)[first.index])
    out: dict[str, Any] = {"n_items": int(len(y)), "n_failures": int(y.sum()),
                           "folds": list(first.folds), "models": {}, "pairs": {},
                           "ranking": {}}
    reps: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    for rule in RULES:
        have = [k for k in names if rule in pooled[k].preds]
        preds = {k: pooled[k].preds[rule] for k in have}
        scores = {k: pooled[k].score for k in have}
        reps[rule] = bootstrap(y, preds, scores, n_resamples=n_resamples,
                               rng=np.random.default_rng([seed, RULES.index(rule)]))
    for k in names:
        p = pooled[k]
        row: dict[str, Any] = {"reference": p.reference, "seeds": list(p.seeds),
                               "is_probability": p.is_probability, **p.extra}
        for rule in RULES:
            if rule not in p.preds:
                continue
            pr = p.preds[rule]
            point: dict[str, float] = {}
            for j in range(pr.shape[0]):
                tp = float(np.sum(pr[j] & y))
                fp = float(np.sum(pr[j] & ~y))
                fn = float(np.sum(~pr[j] & y))
                vals = {"precision": tp / (tp + fp) if tp + fp else 0.0,
                        "recall": tp / (tp + fn) if tp + fn else 0.0,
                        "f1": 2 * tp / (2 * tp + fp + fn) if tp + fp + fn else 0.0,
                        "accuracy": float(np.mean(pr[j] == y))}
                for m, v in vals.items():
                    point[m] = point.get(m, 0.0) + v / pr.shape[0]
            r = reps[rule][k]
            row[rule] = {m: _fmt_ci(point[m], percentile_ci(r[m])) for m in point}
            cms = [[[int(np.sum(~pr[j] & ~y)), int(np.sum(pr[j] & ~y))],
                    [int(np.sum(~pr[j] & y)), int(np.sum(pr[j] & y))]] for j in range(len(pr))]
            row[rule]["confusion_matrix_mean"] = np.mean(cms, axis=0).tolist()
            row[rule]["by_outcome"] = _shares(pr, groups)
            row[rule]["threshold_mean"] = float(np.mean(p.thresholds[rule]))
        aucs = reps["val"][k]
        from sklearn.metrics import average_precision_score, roc_auc_score

        row["roc_auc"] = _fmt_ci(float(np.mean([roc_auc_score(y, s) for s in p.score])),
                                 percentile_ci(aucs["roc_auc"]))
        row["pr_auc"] = _fmt_ci(float(np.mean([average_precision_score(y, s)
                                               for s in p.score])),
                                percentile_ci(aucs["pr_auc"]))
        if p.is_probability:
            cals = [calibration(y, s, n_bins) for s in p.score]
            row["brier"] = float(np.mean([c["brier"] for c in cals]))
            row["ece"] = float(np.mean([c["ece"] for c in cals]))
            row["reliability"] = calibration(np.tile(y, len(p.score)), p.score.ravel(),
                                             n_bins)["reliability"]
        out["models"][k] = row
    for rule in RULES:
        have = [k for k in names if rule in pooled[k].preds]
        pairs = list(combinations(have, 2))
        diffs = {pq: paired_difference(reps[rule][pq[0]]["f1"], reps[rule][pq[1]]["f1"])
                 for pq in pairs}
        mcn = {pq: mcnemar(majority(pooled[pq[0]].preds[rule], pooled[pq[0]].score) == y,
                           majority(pooled[pq[1]].preds[rule], pooled[pq[1]].score) == y)
               for pq in pairs}
        p_boot = holm([diffs[pq].p for pq in pairs])
        p_mcn = holm([mcn[pq].p for pq in pairs])
        better: dict[tuple[str, str], bool] = {}
        rows = []
        for i, (a, b) in enumerate(pairs):
            d = diffs[(a, b)]
            sig = bool(p_boot[i] < ALPHA)
            if sig:
                better[(a, b) if d.mean > 0 else (b, a)] = True
            rows.append({"a": a, "b": b, "delta_f1": d.mean, "ci": [d.lo, d.hi],
                         "p_bootstrap": d.p, "p_bootstrap_holm": float(p_boot[i]),
                         "significant": sig, "mcnemar_b": mcn[(a, b)].b,
                         "mcnemar_c": mcn[(a, b)].c, "p_mcnemar": mcn[(a, b)].p,
                         "p_mcnemar_holm": float(p_mcn[i])})
        out["pairs"][rule] = rows
        est = {k: out["models"][k][rule]["f1"]["mean"] for k in have}
        out["ranking"][rule] = [r._asdict() for r in significance_ranking(est, better)]
    return out


def ranking_lines(ranking: Sequence[Mapping[str, Any]], label: Mapping[str, str]
                  ) -> list[str]:
    """One line per model: its rank, whom it is significantly better than, whom it ties."""
    lab = (lambda n: label.get(n, n))  # noqa: E731
    lines = []
    for r in ranking:
        bt = ", ".join(lab(n) for n in r["better_than"]) or "none"
        tied = ", ".join(lab(n) for n in r["tied_with"]) or "none"
        lines.append(f"{r['rank']}. **{lab(r['name'])}** (F1 {100 * r['estimate']:.1f}): "
                     f"significantly better than {bt}; tied with {tied}")
    return lines


def finite(x: float | None) -> bool:
    return x is not None and not (isinstance(x, float) and math.isnan(x))
