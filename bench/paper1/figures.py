"""The benchmark's figures (matplotlib, Agg): F1 with CIs, Fig. 6, reliability, AEAD ROC,
pairwise differences. Each takes the ``results.json`` document and a path."""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from bench.paper1.paper import DATASET_LABELS, DATASETS, LABELS, PAPER_ROW, TABLE2, TABLE3
from bench.paper1.references import LABELS as REF_LABELS


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def label(name: str) -> str:
    return LABELS.get(name, REF_LABELS.get(name.removeprefix("ref:"), name))


def _datasets(doc: dict[str, Any]) -> list[str]:
    return [d for d in DATASETS if d in doc["datasets"]]


def f1_with_ci(doc: dict[str, Any], path: Path, rule: str = "p0.5") -> None:
    """Test F1 (mean, 95 % CI) per dataset and model; references as hatched bars; the
    paper's value as a black diamond."""
    plt = _plt()
    ds = _datasets(doc)
    fig, axes = plt.subplots(1, len(ds), figsize=(5.2 * len(ds), 4.6), squeeze=False)
    for ax, d in zip(axes[0], ds):
        models = doc["datasets"][d]["models"]
        names = list(models)
        x = np.arange(len(names))
        for i, n in enumerate(names):
            f = models[n][rule]["f1"]
            ref = models[n]["reference"]
            lo, hi = f["ci"]
            ax.bar(i, 100 * f["mean"], 0.7, color="0.8" if ref else f"C{i % 10}",
                   hatch="//" if ref else None, edgecolor="0.3")
            ax.errorbar(i, 100 * f["mean"], yerr=[[100 * (f["mean"] - lo)],
                                                   [100 * (hi - f["mean"])]],
                        color="k", capsize=3, lw=1)
            row = PAPER_ROW.get(n)
            paper = (TABLE2.get(row, {}).get(d) if row else None) or (
                TABLE3.get(n) if d == "combination" else None)
            if paper is not None:
                ax.plot(i, paper[2], "kd", ms=6)
        ax.set_xticks(x, [label(n) for n in names], rotation=60, ha="right", fontsize=7)
        ax.set_ylim(0, 118)  # headroom above 100 for the legend, clear of every bar
        ax.set_yticks(range(0, 101, 20))
        ax.set_ylabel("test F1 [%], mean and 95 % CI")
        ax.set_title(f"{DATASET_LABELS[d]} (n = {doc['datasets'][d]['n_items']}, "
                     f"{doc['datasets'][d]['n_failures']} failures)", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    axes[0][0].legend(handles=[Line2D([], [], color="k", marker="d", ls="", label="paper "
                                      "(real robot)"),
                               Patch(facecolor="0.8", hatch="//", edgecolor="0.3",
                                     label="reference rule")],
                         fontsize=7, loc="upper right", ncol=2)
    fig.suptitle(textwrap.fill(f"f2f bench paper1, scale {doc['header']['scale']}: "
                               f"{doc['header']['protocol']}", min(150, int(11 * 5.2 * len(ds)))),
                 fontsize=8)  # ~11 characters per inch at this size
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def confusion(doc: dict[str, Any], path: Path, models: list[str], rule: str = "p0.5") -> None:
    """Fig. 6: confusion matrices (mean counts over init seeds, pooled test folds) per
    dataset (columns) and model (rows)."""
    plt = _plt()
    ds = _datasets(doc)
    models = [m for m in models if all(m in doc["datasets"][d]["models"] for d in ds)]
    width = max(3.0 * len(ds), 5.0)  # one dataset: room for the title and the row labels
    fig, axes = plt.subplots(len(models), len(ds), figsize=(width, 2.6 * len(models)),
                             squeeze=False)
    for i, m in enumerate(models):
        for j, d in enumerate(ds):
            ax = axes[i][j]
            cm = np.asarray(doc["datasets"][d]["models"][m][rule]["confusion_matrix_mean"])
            ax.imshow(cm / np.maximum(cm.sum(axis=1, keepdims=True), 1e-9), cmap="Blues",
                      vmin=0, vmax=1)  # row shares
            for (r, c), v in np.ndenumerate(cm):
                share = v / max(cm[r].sum(), 1e-9)
                ax.text(c, r, f"{v:.0f}\n{100 * share:.1f}%", ha="center", va="center",
                        fontsize=8, color="white" if share > 0.6 else "black")
            ax.set_xticks([0, 1], ["success", "failure"], fontsize=7)
            ax.set_yticks([0, 1], ["success", "failure"], fontsize=7)
            if j == 0:
                ax.set_ylabel(f"{label(m)}\ntrue", fontsize=8)
            if i == len(models) - 1:
                ax.set_xlabel("predicted", fontsize=8)
            if i == 0:
                ax.set_title(DATASET_LABELS[d], fontsize=9)
    fig.suptitle(textwrap.fill("Fig. 6: confusion matrices on the pooled test folds (p >= 0.5; "
                               "mean counts over init seeds, row shares)", int(10 * width)),
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def reliability(doc: dict[str, Any], path: Path, models: list[str]) -> None:
    """Reliability diagram per dataset: observed failure rate against mean predicted
    probability per bin (marker area ~ bin count); the diagonal is perfect calibration."""
    plt = _plt()
    ds = _datasets(doc)
    fig, axes = plt.subplots(1, len(ds), figsize=(4.4 * len(ds), 4.2), squeeze=False)
    for ax, d in zip(axes[0], ds):
        ax.plot([0, 1], [0, 1], "k--", lw=0.8)
        for i, m in enumerate(models):
            row = doc["datasets"][d]["models"].get(m)
            if row is None or "reliability" not in row:
                continue
            bins = row["reliability"]
            xs = [b["mean_prob"] for b in bins]
            ys = [b["failure_rate"] for b in bins]
            ns = np.asarray([b["n"] for b in bins], dtype=float)
            ax.plot(xs, ys, "-", color=f"C{i}", lw=1,
                    label=f"{label(m)} (ECE {row['ece']:.3f}, Brier {row['brier']:.3f})")
            ax.scatter(xs, ys, s=8 + 120 * ns / ns.sum(), color=f"C{i}")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_xlabel("mean predicted failure probability")
        ax.set_ylabel("observed failure rate")
        ax.set_title(DATASET_LABELS[d], fontsize=9)
        ax.legend(fontsize=6, loc="upper left")
    fig.suptitle("Reliability (10 equal-width bins, test items of every run)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def aead_roc(doc: dict[str, Any], path: Path) -> None:
    """The AEAD's ROC (faulty vs clean test frames) per dataset, each fold's curve and the
    operating point of its calibrated threshold."""
    plt = _plt()
    aead = doc.get("aead", {})
    ds = [d for d in DATASETS if d in aead]
    fig, axes = plt.subplots(1, max(len(ds), 1), figsize=(4.2 * max(len(ds), 1), 4.0),
                             squeeze=False)
    for ax, d in zip(axes[0], ds):
        a = aead[d]
        for k, c in enumerate(a["curves"]):
            ax.plot(c["fpr"], c["tpr"], color=f"C{k}", lw=1,
                    label=f"fold {c['fold']} (AUC {c['roc_auc']:.3f})")
            ax.plot([c["point_fpr"]], [c["point_tpr"]], "o", color=f"C{k}", ms=4)
        ax.plot([0, 1], [0, 1], "k:", lw=0.8)
        lo, hi = a["roc_auc"]["ci"]
        ax.set_title(f"{DATASET_LABELS[d]}: ROC AUC {a['roc_auc']['mean']:.3f} "
                     f"[{lo:.3f}, {hi:.3f}]", fontsize=8)
        ax.set_xlabel("false-positive rate (clean frames flagged)")
        ax.set_ylabel("true-positive rate (faulty frames flagged)")
        ax.legend(fontsize=6, loc="lower right")
    fig.suptitle(textwrap.fill(
        "AEAD: faulty vs clean test frames (dots: the calibrated threshold, rule "
        f"{next(iter(aead.values()))['threshold_rule'] if aead else '-'})",
        int(11 * 4.2 * max(len(ds), 1))), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def pairwise(doc: dict[str, Any], path: Path, rule: str = "p0.5") -> None:
    """Per dataset, the F1 difference row - column [points] of every pair, * where Holm's
    adjusted paired-bootstrap p < 0.05."""
    plt = _plt()
    ds = _datasets(doc)
    ks = [len(doc["datasets"][d]["models"]) for d in ds]
    cell = 0.42  # inches per matrix cell: room for "+100.0*" at the font below
    fig, axes = plt.subplots(1, len(ds), figsize=(sum(cell * k + 1.6 for k in ks),
                                                  cell * max(ks) + 2.2),
                             squeeze=False, gridspec_kw={"width_ratios": ks})
    for ax, d, k in zip(axes[0], ds, ks):
        names = list(doc["datasets"][d]["models"])
        mat = np.full((k, k), np.nan)
        sig = np.zeros((k, k), bool)
        for p in doc["datasets"][d]["pairs"][rule]:
            i, j = names.index(p["a"]), names.index(p["b"])
            mat[i, j], mat[j, i] = 100 * p["delta_f1"], -100 * p["delta_f1"]
            sig[i, j] = sig[j, i] = p["significant"]
        lim = np.nanmax(np.abs(mat)) if np.isfinite(mat).any() else 1.0
        lim = lim if lim > 0 else 1.0
        ax.imshow(mat, cmap="RdBu", vmin=-lim, vmax=lim)
        for (i, j), v in np.ndenumerate(mat):
            if np.isfinite(v):
                ax.text(j, i, f"{v:+.0f}{'*' if sig[i, j] else ''}", ha="center",
                        va="center", fontsize=5.5,
                        color="white" if abs(v) > 0.6 * lim else "black")
        ax.set_xticks(range(k), [label(n) for n in names], rotation=60, ha="right",
                      rotation_mode="anchor", fontsize=6)
        ax.set_yticks(range(k), [label(n) for n in names], fontsize=6)
        ax.tick_params(length=2, pad=2)
        ax.set_title(f"{DATASET_LABELS[d]}: F1 row - column [points]", fontsize=8)
    fig.suptitle("Paired F1 differences on the same test items (* Holm-adjusted paired "
                 "bootstrap p < 0.05)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
