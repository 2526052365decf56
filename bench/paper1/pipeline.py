"""``f2f bench paper1`` end to end: data, the training grid, the analysis, the report.

    doc = run(get_scale("small"), Path("out/paper1"), device="cpu")

Writes ``OUT/results.json`` (every number), ``OUT/report.md`` and the figures beside it;
the training runs go to ``OUT/runs/``, the datasets to ``data_dir`` (reused by config hash).
"""

from __future__ import annotations

import json
import logging
import math
import os
import platform
import resource
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bench.paper1 import figures, report
from bench.paper1.analysis import Pooled, Run, analyse_dataset, pool
from bench.paper1.datasets import BenchData, ensure_datasets
from bench.paper1.paper import DATASETS
from bench.paper1.references import STRATIFIED, fit_and_shift, rule_scores, strata
from bench.paper1.runner import load_predictions, plan, run_all, run_dir
from bench.paper1.scales import Scale
from datagen.provenance import git_commit
from f2f import jsonio
from learn.dataset import kfold_split, open_dataset
from learn.stats import bootstrap, percentile_ci

log = logging.getLogger(__name__)


def device_description(device: str) -> str:
    cpu = platform.processor() or "cpu"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    text = f"{cpu}, {os.cpu_count()} cores, torch {torch.__version__}"
    if device.startswith("cuda") and torch.cuda.is_available():
        text += f", CUDA {torch.cuda.get_device_name()}"
    return text + f" (training on {device})"


def default_profile() -> str:
    """The Panda profile ``f2f generate`` uses when none is named."""
    import inspect

    from datagen.sample import make_spec

    return str(inspect.signature(make_spec).parameters["profile"].default)


def _cpu_seconds() -> float:
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def dataset_files(data: dict[str, BenchData]) -> dict[str, tuple[str, ...]]:
    return {"blur": (str(data["blur"].path),), "noise": (str(data["noise"].path),),
            "combination": (str(data["blur"].path), str(data["noise"].path))}


def model_runs(runs: Path, dataset: str, model: str, scale: Scale) -> list[Run]:
    out = []
    for fold in scale.folds:
        for seed in scale.seeds:
            z = load_predictions(run_dir(runs, dataset, model, fold, seed))
            out.append(Run(model, fold, seed, z["val_index"], z["val_label"], z["val_prob"],
                           z["test_index"], z["test_label"], z["test_prob"],
                           float(z["val_threshold"])))
    return out


def reference_runs(paths: tuple[str, ...], labels: np.ndarray, scale: Scale
                   ) -> dict[str, list[Run]]:
    """Each reference rule as runs over the same folds (threshold fitted on each fold's
    train + validation rows), one "seed"."""
    scores = rule_scores(paths)
    groups = strata(paths)
    out: dict[str, list[Run]] = {}
    for name, s in scores.items():
        runs = []
        for fold in scale.folds:
            sp = kfold_split(labels, fold, scale.n_folds, 0, scale.val_frac)
            fit = np.sort(np.concatenate([sp.train, sp.val]))
            shifted = fit_and_shift(s, labels, fit, groups if name in STRATIFIED else None)
            runs.append(Run(f"ref:{name}", fold, 0, sp.val, labels[sp.val], shifted[sp.val],
                            sp.test, labels[sp.test], shifted[sp.test], 0.0,
                            is_probability=False))
        out[f"ref:{name}"] = runs
    return out


def aead_summary(runs: Path, dataset: str, scale: Scale, n_resamples: int) -> dict[str, Any]:
    """ROC per fold, pooled ROC AUC with a bootstrap CI over frames, and the calibrated
    threshold's precision / recall / F1 (mean over folds)."""
    from sklearn.metrics import roc_curve

    curves, ys, ss, mets = [], [], [], []
    rule = ""
    for fold in scale.folds:
        d = run_dir(runs, dataset, "aead", fold, scale.seeds[0])
        z = load_predictions(d)
        res = json.loads((d / "test_metrics.json").read_text())
        y, s, thr = z["test_label"], z["test_prob"], float(z["val_threshold"])
        fpr, tpr, _ = roc_curve(y, s)
        keep = np.unique(np.linspace(0, len(fpr) - 1, min(len(fpr), 200)).astype(int))
        pred = s > thr
        curves.append({"fold": fold, "fpr": fpr[keep].tolist(), "tpr": tpr[keep].tolist(),
                       "roc_auc": math.nan if res["roc_auc"] is None else float(res["roc_auc"]),
                       "point_fpr": float(pred[y == 0].mean()) if (y == 0).any() else 0.0,
                       "point_tpr": float(pred[y == 1].mean()) if (y == 1).any() else 0.0})
        ys.append(y)
        ss.append(s)
        mets.append(res)
        rule = str(res.get("threshold_rule", ""))
    # Folds' scores are on one scale only per fold (each its own AEAD), so the pooled AUC
    # resamples each fold's frames and averages the folds' AUCs.
    reps = np.mean([bootstrap(y, {"a": s > 0}, {"a": s}, n_resamples=n_resamples,
                              rng=np.random.default_rng(k))["a"]["roc_auc"]
                    for k, (y, s) in enumerate(zip(ys, ss))], axis=0)
    return {"threshold_rule": rule, "curves": curves,
            "roc_auc": {"mean": float(np.mean([c["roc_auc"] for c in curves])),
                        "ci": list(percentile_ci(reps))},
            **{k: float(np.mean([m[k] for m in mets])) for k in ("precision", "recall", "f1")}}


def table1_rows(paths: list[Path]) -> list[dict[str, Any]]:
    """Table I's rows with Wilson CIs; none for files without the paper's fault columns."""
    from bench.table1 import LABEL, table, wilson
    from datagen.errors import DatasetError

    rows = []
    try:
        bins = table(paths)
    except DatasetError as e:
        log.warning("Table I skipped: %s", e)
        return []
    for r in bins:
        rows.append({"fault": LABEL[r.fault], "bin": r.label(), "n": r.n,
                     "n_success": r.n_success, "n_failure": r.n_failure, "rate": r.rate,
                     "ci": list(wilson(r.n_failure, r.n)), "rate_clean": r.rate_clean,
                     "paper_success": r.paper_success, "paper_failure": r.paper_failure,
                     "paper_rate": r.paper_rate})
    return rows


def inference_table(scale: Scale, threads: int) -> dict[str, Any]:
    from bench.bench_models import time_forms
    from learn.inference import APPLIED

    s = time_forms(["mfp", "fino", "paad", "cui"], ["eager", "eager_channels_last", "optimised"],
                   batch_size=scale.infer_batch_size, batches=scale.infer_batches,
                   warmup=scale.infer_warmup,
                   budget_s=scale.infer_budget_s, threads=threads,
                   compile_=scale.infer_compile)
    s["applied"] = APPLIED
    s["device"] = device_description("cpu").split(" (")[0] + (
        f" + {s['cuda_device']}" if s.get("cuda_device") else "")
    return s


def external_files(files: dict[str, Path]) -> dict[str, BenchData]:
    """Given Blur and Noise files (not generated here) as :class:`BenchData`."""
    from learn.dataset import file_sha256

    return {k: BenchData(k, Path(p), "external", file_sha256(p), True, 0.0)
            for k, p in files.items()}


def run(scale: Scale, out: Path, *, device: str = "cpu", data_dir: Path | None = None,
        workers: int = 1, threads: int = 1, inference: bool = True, progress: bool = True,
        command: str = "", files: dict[str, Path] | None = None) -> dict[str, Any]:
    """The whole benchmark; returns the results document (also written to OUT).

    ``files``: existing ``{"blur": path, "noise": path}`` to use instead of generating."""
    t0, c0 = time.perf_counter(), _cpu_seconds()
    stages: dict[str, dict[str, float]] = {}
    mark = [t0, c0]

    def stage(name: str) -> None:  # wall and CPU (this process + its reaped workers)
        t, c = time.perf_counter(), _cpu_seconds()
        stages[name] = {"wall_s": t - mark[0], "cpu_s": c - mark[1]}
        mark[:] = [t, c]

    started = datetime.now(timezone.utc).isoformat(timespec="seconds")
    commit = git_commit()  # the code that runs, not whatever is checked out at the end
    out.mkdir(parents=True, exist_ok=True)
    runs = out / "runs"
    data = external_files(files) if files else ensure_datasets(
        data_dir or out / "data", scale.n_per_fault, scale.data_seeds, scale.profile,
        workers=max(workers * threads, 1), progress=progress, blur_preset=scale.blur_preset)
    stage("datasets")
    sets = dataset_files(data)
    records = run_all(plan(scale, {k: v.path for k, v in data.items()}, runs, device,
                           threads), workers, progress)
    stage("training")
    doc: dict[str, Any] = {"datasets": {}, "aead": {}, "runs": records,
                           "ablations": list(scale.ablations)}
    for d in (d for d in DATASETS if d in scale.datasets):
        ds = open_dataset(list(sets[d]))
        models = list(scale.models) + (list(scale.ablations) if d == "combination" else [])
        extra = [m for m in dict.fromkeys(r["model"] for r in records if r["dataset"] == d)
                 if m not in models and m != "aead"]
        pooled: dict[str, Pooled] = {m: pool(m, model_runs(runs, d, m, scale))
                                     for m in models + extra}
        for name, rr in reference_runs(sets[d], ds.labels, scale).items():
            pooled[name] = pool(name, rr, reference=True)
        doc["datasets"][d] = analyse_dataset(d, pooled, ds.outcomes, ds.failure_clean,
                                             scale.n_resamples, seed=DATASETS.index(d))
        doc["aead"][d] = aead_summary(runs, d, scale, min(scale.n_resamples, 1000))
        ds.close()
    doc["table1"] = table1_rows([data["blur"].path, data["noise"].path])
    stage("analysis")
    if inference:
        doc["inference"] = inference_table(scale, max(workers * threads, 1))
        stage("inference")
    doc["header"] = {
        "scale": scale.name, "protocol": scale.protocol(), "command": command,
        "device": device_description(device), "commit": commit,
        "profile": scale.profile or f"{default_profile()} (the default)",
        "blur_preset": scale.blur_preset,
        "started_utc": started,
        "wall_s": time.perf_counter() - t0, "cpu_s": _cpu_seconds() - c0, "stages": stages,
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "workers": workers, "threads": threads,
        "datasets": {k: {"path": str(v.path), "n": scale.n_per_fault,
                         "config_hash": v.config_hash, "sha256": v.sha256,
                         "reused": v.reused, "seconds": v.seconds} for k, v in data.items()},
        "scale_config": {k: (list(v) if isinstance(v, tuple) else v)
                         for k, v in scale.__dict__.items()},
    }
    write(doc, out)
    stage("report")  # figures and report.md: after the header, so in results.json only
    doc["header"]["wall_s"], doc["header"]["cpu_s"] = (time.perf_counter() - t0,
                                                       _cpu_seconds() - c0)
    (out / "results.json").write_text(jsonio.dumps(doc, indent=1, default=float))
    return doc


def write(doc: dict[str, Any], out: Path) -> None:
    """results.json, the figures and report.md from the results document."""
    (out / "results.json").write_text(jsonio.dumps(doc, indent=1, default=float))
    from bench.table1 import plot as table1_plot
    from bench.table1 import table

    first: dict[str, Any] = next(iter(doc["datasets"].values()), {})
    main = [m for m in ("mfp", "fino", "paad", "paad_frozen", "cui", "cui_flatten")
            if m in first.get("models", {})]
    figures.f1_with_ci(doc, out / "f1_ci.png")
    figures.confusion(doc, out / "fig6_confusion.png", main)
    figures.reliability(doc, out / "reliability.png", main)
    figures.aead_roc(doc, out / "aead_roc.png")
    figures.pairwise(doc, out / "pairwise.png")
    if doc["table1"]:
        paths = [Path(v["path"]) for v in doc["header"]["datasets"].values()]
        table1_plot(table(paths), out / "table1.png")
    (out / "report.md").write_text(report.render(doc))
