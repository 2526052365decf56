"""``report.md`` from the ``results.json`` document: the paper's Tables I-III with ours
beside them, the significance-aware rankings, calibration, per-outcome recall, the AEAD and
inference, each table saying what is and is not significant."""

from __future__ import annotations

import math
from typing import Any

from bench.paper1.analysis import ALPHA, RULE_LABEL, ranking_lines
from bench.paper1.figures import label
from bench.paper1.paper import DATASET_LABELS, DATASETS, INFERENCE_MS, PAPER_ROW, TABLE2, TABLE3

FIGURES = {
    "f1_ci.png": "Test F1 with 95 % CIs per dataset (paper: diamonds; references hatched)",
    "fig6_confusion.png": "Fig. 6: confusion matrices on the pooled test folds",
    "reliability.png": "Reliability diagrams (calibration) of every predictor",
    "aead_roc.png": "The AEAD's ROC: faulty vs clean test frames",
    "pairwise.png": "Paired F1 differences (Holm-significant pairs starred)",
    "table1.png": "Table I: failure rate per fault-parameter bin, with the paper's",
}


def pct(x: float) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}"


def ci_cell(m: dict[str, Any], scale: float = 100.0, digits: int = 1) -> str:
    if m is None or m.get("mean") is None or math.isnan(m["mean"]):
        return "-"
    lo, hi = m["ci"]
    return f"{scale * m['mean']:.{digits}f} [{scale * lo:.{digits}f}, {scale * hi:.{digits}f}]"


def _paper(name: str, dataset: str) -> tuple[float, float, float] | None:
    row = PAPER_ROW.get(name)
    if row is not None and dataset in TABLE2.get(row, {}):
        return TABLE2[row][dataset]
    return TABLE3.get(name) if dataset == "combination" else None


def header(doc: dict[str, Any]) -> list[str]:
    h = doc["header"]
    lines = [f"# f2f bench paper1 — scale `{h['scale']}`", "",
             "| | |", "|---|---|",
             f"| command | `{h['command']}` |",
             f"| protocol (every model) | {h['protocol']} |",
             f"| device | {h['device']} |",
             f"| commit | `{h['commit']}` |",
             f"| Panda pipeline | profile `{h['profile']}`, Blur dataset from preset "
             f"`{h.get('blur_preset', 'blur')}` |",
             f"| started (UTC) | {h['started_utc']} |",
             f"| wall time | {h['wall_s'] / 60:.1f} min (CPU {h['cpu_s'] / 60:.1f} min; load "
             f"average at the end {h['load_average']}) |"]
    if h.get("stages"):
        lines.append("| time per stage | " + "; ".join(
            f"{k} {v['wall_s'] / 60:.1f} min wall, {v['cpu_s'] / 60:.1f} min CPU"
            for k, v in h["stages"].items()) + " (CPU: this process and its finished "
            "workers) |")
    for name, d in h["datasets"].items():
        lines.append(f"| data `{name}` | `{d['path']}`: {d['n']} samples, config hash "
                     f"`{d['config_hash']}`, sha256 `{d['sha256'][:16]}…`, "
                     f"{'reused' if d['reused'] else 'generated'} |")
    return lines + [""]


def table1(doc: dict[str, Any]) -> list[str]:
    lines = ["## Table I: fault parameters and failure distributions", "",
             "| fault | bin | n | #S / #F | failure rate [95 % CI] | same seeds, clean image | "
             "paper #S / #F | paper rate |", "|---|---|---|---|---|---|---|---|"]
    for r in doc["table1"]:
        lines.append(f"| {r['fault']} | {r['bin']} | {r['n']} | {r['n_success']} / "
                     f"{r['n_failure']} | {pct(r['rate'])} % [{pct(r['ci'][0])}, "
                     f"{pct(r['ci'][1])}] | {pct(r['rate_clean'])} % | {r['paper_success']} / "
                     f"{r['paper_failure']} | {pct(r['paper_rate'])} % |")
    return lines + [""]


def table2_compact(doc: dict[str, Any], rule: str = "p0.5") -> list[str]:
    ds = [d for d in DATASETS if d in doc["datasets"]]
    lines = ["## Table II: failure prediction, the paper's layout", "",
             f"Precision / recall / F1 [%] at {RULE_LABEL[rule]}, mean over init seeds on the "
             "pooled test folds with the 95 % bootstrap CI of F1; the paper's (real robot) in "
             "parentheses. Reference rows use their threshold fitted on train + validation.",
             "", "| model | " + " | ".join(DATASET_LABELS[d] for d in ds) + " |",
             "|---|" + "---|" * len(ds)]
    names = list(dict.fromkeys(n for d in ds for n in doc["datasets"][d]["models"]
                               if n not in doc["ablations"]))
    for n in names:
        cells = []
        for d in ds:
            m = doc["datasets"][d]["models"].get(n)
            if m is None:
                cells.append("-")
                continue
            r = m[rule]
            paper = _paper(n, d)
            pp = f" ({paper[0]:.2f} / {paper[1]:.2f} / {paper[2]:.2f})" if paper else ""
            cells.append(f"{pct(r['precision']['mean'])} / {pct(r['recall']['mean'])} / "
                         f"**{ci_cell(r['f1'])}**{pp}")
        lines.append(f"| {label(n)} | " + " | ".join(cells) + " |")
    return lines + [""]


def table2_full(doc: dict[str, Any], d: str) -> list[str]:
    a = doc["datasets"][d]
    lines = [f"### {DATASET_LABELS[d]}: {a['n_items']} pooled test items, {a['n_failures']} "
             f"failures (folds {a['folds']})", "",
             "| model | precision | recall | F1 @ 0.5 | F1 @ val. threshold (mean thr.) | "
             "ROC AUC | PR AUC | Brier | ECE |", "|---|---|---|---|---|---|---|---|---|"]
    for n, m in a["models"].items():
        r05, rv = m["p0.5"], m["val"]
        cal = (f"{m['brier']:.3f} | {m['ece']:.3f}" if "brier" in m else "- | -")
        lines.append(f"| {label(n)}{' (reference)' if m['reference'] else ''} | "
                     f"{ci_cell(r05['precision'])} | {ci_cell(r05['recall'])} | "
                     f"{ci_cell(r05['f1'])} | {ci_cell(rv['f1'])} "
                     f"({rv['threshold_mean']:.2f}) | {ci_cell(m['roc_auc'], 1, 3)} | "
                     f"{ci_cell(m['pr_auc'], 1, 3)} | {cal} |")
    return lines + [""]


def table3(doc: dict[str, Any], rule: str = "p0.5") -> list[str]:
    a = doc["datasets"].get("combination")
    if a is None:
        return []
    lines = ["## Table III: ablation study (Combination)", "",
             "| model | precision | recall | F1 [95 % CI] | paper P / R / F1 |",
             "|---|---|---|---|---|"]
    for n in (*doc["ablations"], "mfp"):
        m = a["models"].get(n)
        if m is None:
            continue
        r = m[rule]
        p = TABLE3.get(n)
        lines.append(f"| {label(n)} | {pct(r['precision']['mean'])} | "
                     f"{pct(r['recall']['mean'])} | {ci_cell(r['f1'])} | "
                     f"{'{:.2f} / {:.2f} / {:.2f}'.format(*p) if p else '-'} |")
    return lines + [""]


def significance(doc: dict[str, Any], d: str, rule: str) -> list[str]:
    a = doc["datasets"][d]
    lines = [f"### {DATASET_LABELS[d]}, F1 at {RULE_LABEL[rule]}", "",
             "Rank = 1 + the number of rows significantly better (Holm-adjusted paired "
             f"bootstrap p < {ALPHA}); equal ranks are ties, and a row is ordered above another "
             "only where that difference is significant.", ""]
    labels = {n: label(n) for n in a["models"]}
    lines += [f"- {s}" for s in ranking_lines(a["ranking"][rule], labels)]
    return lines + [""]


def pairs_table(doc: dict[str, Any], d: str, rule: str) -> list[str]:
    a = doc["datasets"][d]
    lines = [f"Pairs on {DATASET_LABELS[d]} (F1 at {RULE_LABEL[rule]}; ΔF1 = row A - row B "
             "in points with its 95 % paired bootstrap CI; McNemar's exact test on the majority "
             "prediction over seeds, b = A right and B wrong, c = the reverse):", "",
             "| A | B | ΔF1 [95 % CI] | p (bootstrap, Holm) | McNemar b / c | p (McNemar, "
             "Holm) | significant |", "|---|---|---|---|---|---|---|"]
    for p in a["pairs"][rule]:
        lines.append(f"| {label(p['a'])} | {label(p['b'])} | {100 * p['delta_f1']:+.1f} "
                     f"[{100 * p['ci'][0]:+.1f}, {100 * p['ci'][1]:+.1f}] | "
                     f"{p['p_bootstrap']:.3f} ({p['p_bootstrap_holm']:.3f}) | "
                     f"{p['mcnemar_b']} / {p['mcnemar_c']} | {p['p_mcnemar']:.3g} "
                     f"({p['p_mcnemar_holm']:.3g}) | {'yes' if p['significant'] else 'no'} |")
    return lines + [""]


def by_outcome(doc: dict[str, Any], rule: str = "p0.5") -> list[str]:
    lines = ["## Which failures each model catches", "",
             "Share flagged as failing at p >= 0.5 (mean over seeds, 95 % Wilson interval) per "
             "ground-truth group: `success` is the false-positive rate, a failure outcome its "
             "recall; fault-caused = the same seed succeeds with the clean image, "
             "clean-caused = it fails without the fault too.", ""]
    for d in DATASETS:
        a = doc["datasets"].get(d)
        if a is None:
            continue
        groups = list(dict.fromkeys(g for m in a["models"].values()
                                    for g in m[rule]["by_outcome"]))
        lines += [f"**{DATASET_LABELS[d]}**", "",
                  "| model | " + " | ".join(
                      f"{g} (n={next(m[rule]['by_outcome'][g]['n'] for m in a['models'].values() if g in m[rule]['by_outcome'])})"  # noqa: E501
                      for g in groups) + " |", "|---|" + "---|" * len(groups)]
        for n, m in a["models"].items():
            cells = []
            for g in groups:
                s = m[rule]["by_outcome"].get(g)
                cells.append("-" if s is None else
                             f"{pct(s['flagged'])} [{pct(s['ci'][0])}, {pct(s['ci'][1])}]")
            lines.append(f"| {label(n)} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def aead_section(doc: dict[str, Any]) -> list[str]:
    aead = doc.get("aead") or {}
    if not aead:
        return []
    lines = ["## AEAD (anomaly detector)", "",
             "Trained on the clean frames of each fold's training split only; test: every "
             "faulty frame (positive) against every clean frame (negative) of the fold's test "
             "items.", "", "| dataset | threshold rule | precision | recall | F1 | ROC AUC "
             "[95 % CI] |", "|---|---|---|---|---|---|"]
    for d, a in aead.items():
        lines.append(f"| {DATASET_LABELS[d]} | {a['threshold_rule']} | {pct(a['precision'])} | "
                     f"{pct(a['recall'])} | {pct(a['f1'])} | {ci_cell(a['roc_auc'], 1, 3)} |")
    return lines + ["", "![AEAD ROC](aead_roc.png)", ""]


def inference(doc: dict[str, Any]) -> list[str]:
    inf = doc.get("inference")
    if not inf:
        return []
    forms = inf["forms"]
    models = list(dict.fromkeys(r["model"] for r in inf["rows"]))
    lines = [f"## Inference: ms per batch of {inf['batch_size']} at "
             f"{inf['input'][0]}x{inf['input'][1]}", "",
             "Each form is applied to every model alike (`learn.inference`): "
             + "; ".join(f"`{f}` = {a}" for f, a in inf["applied"].items() if f in forms)
             + ". Ratios compare models within one form (eager with eager, optimised with "
             "optimised). `FastMFP` is an MFP-only schedule, listed apart. Mean (batches "
             f"timed); {inf['threads']} threads; device {inf['device']}.", "",
             "| model | " + " | ".join(forms) + " | paper (RTX 3050, GPU) |",
             "|---|" + "---|" * (len(forms) + 1)]
    for dev in dict.fromkeys(r["device"] for r in inf["rows"]):
        for m in models:
            cells = []
            for f in forms:
                r = next((x for x in inf["rows"] if x["model"] == m and x["form"] == f
                          and x["device"] == dev), None)
                ratio = inf["ratios"].get(f"{dev}/{f}", {}).get(m)
                cells.append("-" if r is None else f"{r['mean_ms']:.1f} ({r['n_batches']})"
                             + (f", {ratio:.1f}x MFP" if ratio else ""))
            lines.append(f"| {label(m)} ({dev}) | " + " | ".join(cells) + " | "
                         f"{INFERENCE_MS.get(m, float('nan')):.2f} |")
        fast = next((x for x in inf["rows"] if x["form"].startswith("fast") and
                     x["device"] == dev), None)
        if fast:
            lines.append(f"| FastMFP, MFP-only ({dev}) | {fast['mean_ms']:.1f} "
                         f"({fast['n_batches']}) |" + " |" * len(forms))
    return lines + [""]


def verdict(doc: dict[str, Any], rule: str = "p0.5") -> list[str]:
    """Plain sentences: which differences are significant, which are not."""
    lines = ["## What is and is not significant", "",
             f"F1 at {RULE_LABEL[rule]}; significant = Holm-adjusted paired bootstrap p < "
             f"{ALPHA} over all pairs of a dataset.", ""]
    for d in DATASETS:
        a = doc["datasets"].get(d)
        if a is None:
            continue
        pairs = {(p["a"], p["b"]): p for p in a["pairs"][rule]}

        def pair(x: str, y: str, pairs: dict[tuple[str, str], Any] = pairs
                 ) -> tuple[float, bool]:
            p = pairs.get((x, y))
            if p is not None:
                return p["delta_f1"], p["significant"]
            p = pairs[(y, x)]
            return -p["delta_f1"], p["significant"]

        models = [n for n, m in a["models"].items() if not m["reference"]]
        refs = [n for n, m in a["models"].items() if m["reference"]]
        top = [label(r["name"]) for r in a["ranking"][rule] if r["rank"] == 1]
        n_sig = sum(p["significant"] for p in a["pairs"][rule])
        lines.append(f"- **{DATASET_LABELS[d]}** ({a['n_items']} test items, "
                     f"{a['n_failures']} failures): {n_sig} of {len(pairs)} pairs differ "
                     f"significantly. Rank 1 (no row significantly better): "
                     f"{', '.join(top)}.")
        if "mfp" in models:
            cmp = []
            for b in models:
                if b == "mfp" or b in doc["ablations"] or b == "paad_backbone":
                    continue
                dlt, sig = pair("mfp", b)
                cmp.append(f"{label(b)} {100 * dlt:+.1f} ({'significant' if sig else 'tied'})")
            lines.append("  - MFP minus each baseline [F1 points]: " + "; ".join(cmp) + ".")
        if refs:
            best = max(refs, key=lambda r: a["models"][r][rule]["f1"]["mean"])
            above = [label(m) for m in models if pair(m, best)[1] and pair(m, best)[0] > 0]
            below = [label(m) for m in models if pair(m, best)[1] and pair(m, best)[0] < 0]
            lines.append(f"  - The best reference rule, *{label(best)}*, scores F1 "
                         f"{pct(a['models'][best][rule]['f1']['mean'])}; significantly above "
                         f"it: {', '.join(above) or 'no model'}; significantly below it: "
                         f"{', '.join(below) or 'no model'}; the other models tie with it.")
    return lines + [""]


def render(doc: dict[str, Any]) -> str:
    lines = header(doc)
    lines += ["![F1 with CIs](f1_ci.png)", ""]
    lines += verdict(doc)
    lines += table1(doc) + ["![Table I](table1.png)", ""]
    lines += table2_compact(doc)
    lines += ["## Table II in full: every metric with its 95 % CI", ""]
    for d in DATASETS:
        if d in doc["datasets"]:
            lines += table2_full(doc, d)
    lines += table3(doc)
    lines += ["## Significance-aware ranking", ""]
    for rule in ("p0.5", "val"):
        for d in DATASETS:
            if d in doc["datasets"]:
                lines += significance(doc, d, rule)
    lines += ["![pairwise](pairwise.png)", ""]
    for d in DATASETS:
        if d in doc["datasets"]:
            lines += pairs_table(doc, d, "p0.5")
    lines += ["## Fig. 6: confusion matrices", "", "![Fig. 6](fig6_confusion.png)", ""]
    lines += ["## Calibration", "", "Brier score and ECE are in the Table II columns; the "
              "decision proceed/terminate needs probabilities that mean what they say.", "",
              "![reliability](reliability.png)", ""]
    lines += by_outcome(doc)
    lines += aead_section(doc)
    lines += inference(doc)
    lines += ["## Files", "", "`results.json` (every number above, machine-readable), "
              "`runs/` (one directory per trained model: model.pt, metrics.csv, "
              "test_metrics.json, predictions.npz), and the figures: "
              + ", ".join(f"`{f}` ({t})" for f, t in FIGURES.items()) + "."]
    return "\n".join(lines) + "\n"
