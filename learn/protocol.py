"""One training protocol for several models, datasets and seeds, and its F1 summary
(``f2f protocol``: :mod:`bench.commands.protocol`).

Every model gets the same protocol (split, epochs, resolution, subset, optimizer) and the
split is the same for all (``split_seed``); only the training seed changes across
``seeds``. One process keeps each dataset's decoded samples in memory for all its runs.
Writes ``OUT/<dataset>/<model>_s<seed>/`` run directories, ``OUT/summary.json`` and
``OUT/summary.md`` (test precision, recall and F1, mean and std over seeds).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import statistics
import textwrap
import time
from pathlib import Path
from typing import Any, ClassVar, Literal

from f2f import jsonio
from f2f.errors import InvalidParameterError
from learn.dataset import ConcatF2F, DataConfig, F2FDataset
from learn.train import TrainConfig, train
from sim.config import Checked, Range, at_least, positive

log = logging.getLogger(__name__)

# The paper's Table II and III F1 [%] (real robot), drawn beside the sim results by ``--plot``.
PAPER_F1: dict[str, dict[str, float]] = {
    "blur": {"fino": 96.90, "paad": 97.88, "cui": 98.70, "mfp": 99.00},
    "noise": {"fino": 83.04, "paad": 84.03, "cui": 78.08, "mfp": 87.75},
    "combination": {"fino": 74.82, "paad": 92.85, "cui": 89.59, "mfp": 94.11,
                    # Table III: the ablations, on Combination
                    "mfp_rgb": 91.56, "mfp_rgb_mask": 92.75, "mfp_rgb_point": 93.71,
                    "mfp_no_w2i": 92.70},
}
MODEL_LABELS: dict[str, str] = {"mfp": "MFP", "fino": "FINO-Net", "paad": "PAAD",
                                "cui": "Cui et al.", "mfp_rgb": "RGB only",
                                "mfp_rgb_mask": "RGB + mask", "mfp_rgb_point": "RGB + point",
                                "mfp_no_w2i": "w/o W2I"}


def _paper_key(dataset: str) -> str | None:
    """'blur_2000' -> 'blur': the Table II column a dataset name stands for, if any."""
    for k in PAPER_F1:
        if dataset.lower().startswith(k):
            return k
    return None


def summarize(results: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """{dataset: {model: {metric_mean, metric_std, n}}} over seeds."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for r in results:
        out.setdefault(r["dataset"], {}).setdefault(r["model"], {})
    for ds, models in out.items():
        for m in models:
            rs = [r for r in results if r["dataset"] == ds and r["model"] == m]
            s: dict[str, float] = {"n": len(rs)}
            for k in ("precision", "recall", "f1", "roc_auc", "pr_auc"):
                v = [math.nan if r[k] is None else float(r[k]) for r in rs]  # None: JSON null
                s[f"{k}_mean"] = statistics.fmean(v)
                s[f"{k}_std"] = statistics.stdev(v) if len(v) > 1 else 0.0
            if all("by_outcome" in r for r in rs):  # runs of older versions lack it
                groups = dict.fromkeys(g for r in rs for g in r["by_outcome"])
                for g in groups:
                    v = [float(r["by_outcome"][g]["flagged"]) for r in rs
                         if r["by_outcome"].get(g, {}).get("n")]
                    if v:
                        s[f"flagged:{g}"] = statistics.fmean(v)
            models[m] = s
    return out


def to_markdown(summary: dict[str, dict[str, dict[str, float]]], protocol: str) -> str:
    lines = [f"Protocol: {protocol}", "",
             "| dataset | model | precision | recall | F1 (mean ± std) | ROC AUC | seeds |",
             "|---|---|---|---|---|---|---|"]
    for ds, models in summary.items():
        for m, s in models.items():
            lines.append(
                f"| {ds} | {m} | {100 * s['precision_mean']:.2f} | {100 * s['recall_mean']:.2f}"
                f" | {100 * s['f1_mean']:.2f} ± {100 * s['f1_std']:.2f} | "
                f"{s['roc_auc_mean']:.3f} | {int(s['n'])} |")
    groups = list(dict.fromkeys(k.split(":", 1)[1] for ms in summary.values()
                                for st in ms.values() for k in st if k.startswith("flagged:")))
    if groups:
        lines += ["", "Share flagged as failing at p = 0.5 by ground truth (mean over seeds; "
                  "success = false-positive rate, a failure kind = its recall):", "",
                  "| dataset | model | " + " | ".join(groups) + " |",
                  "|---|---|" + "---|" * len(groups)]
        for ds, models in summary.items():
            for m, st in models.items():
                cells = [f"{100 * st[f'flagged:{g}']:.1f}%" if f"flagged:{g}" in st else "-"
                         for g in groups]
                lines.append(f"| {ds} | {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_summary(summary: dict[str, dict[str, dict[str, float]]], protocol: str,
                 path: Path) -> None:
    """Grouped bars of test F1 (mean, error bar one std over seeds) per dataset and model,
    with the paper's Tables II/III F1 as a black marker where the dataset names a column."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    datasets = list(summary)
    models = list(dict.fromkeys(m for ds in datasets for m in summary[ds]))
    if not models:
        raise InvalidParameterError("the summary has no runs to plot")
    width = 0.8 / max(len(summary[ds]) for ds in datasets)
    fig, ax = plt.subplots(figsize=(2.5 + 0.5 * sum(len(summary[ds]) for ds in datasets), 4.2))
    labelled: set[str] = set()
    for i, ds in enumerate(datasets):
        here = [m for m in models if m in summary[ds]]
        key = _paper_key(ds)
        for j, m in enumerate(here):
            x, st = i + (j - (len(here) - 1) / 2) * width, summary[ds][m]
            ax.bar([x], [100 * st["f1_mean"]], width * 0.92, yerr=[100 * st["f1_std"]],
                   capsize=2, color=f"C{models.index(m) % 10}",
                   label=None if m in labelled else MODEL_LABELS.get(m, m))
            labelled.add(m)
            ax.text(x, 1, f"n={int(st['n'])}", ha="center", va="bottom", fontsize=6,
                    rotation=90, color="white")
            if key is not None and m in PAPER_F1[key]:
                ax.plot([x], [PAPER_F1[key][m]], "kd", ms=5,
                        label=None if "paper" in labelled else "paper (real robot)")
                labelled.add("paper")
    ax.set_xticks(range(len(datasets)), datasets)
    ax.set_ylabel("test F1 [%] (mean ± std over seeds)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title(textwrap.fill(protocol, 110), fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def merge(dirs: list[str], out: Path, plot: Path | None = None) -> str:
    """Merge protocol outputs (same protocol, disjoint runs) into ``out``; the markdown.
    With ``plot``, also draw the merged F1 there (``plot_summary``)."""
    runs: list[dict[str, Any]] = []
    protocols = set()
    for d in dirs:
        p = Path(d) / "summary.json"
        if not p.is_file():
            raise InvalidParameterError(f"{p} not found: pass directories written by "
                                        "f2f protocol --out DIR")
        doc = json.loads(p.read_text())
        protocols.add(doc["protocol"].split(", seeds")[0])
        runs += doc["runs"]
    if len(protocols) != 1:
        raise InvalidParameterError(f"these outputs ran different protocols: {sorted(protocols)}")
    seeds = sorted({int(r["config"]["seed"]) for r in runs})
    protocol = f"{protocols.pop()}, seeds {seeds}"
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(runs)
    (out / "summary.json").write_text(jsonio.dumps({"protocol": protocol, "summary": summary,
                                                  "runs": runs}, indent=2, default=str))
    md = to_markdown(summary, protocol)
    (out / "summary.md").write_text(md + "\n")
    if plot is not None:
        plot_summary(summary, protocol, plot)
    return md


@dataclasses.dataclass(frozen=True)
class ProtocolConfig(Checked):
    """One protocol for every model, dataset and seed (``f2f protocol``'s options)."""

    models: tuple[str, ...] = ("mfp", "fino", "paad", "cui")
    seeds: tuple[int, ...] = (0, 1, 2)
    epochs: int = 50
    height: int = 240
    width: int = 320
    max_samples: int = 0
    batch_size: int = 32
    lr: float = 5e-5  # Adam lr (paper: 5e-5)
    split_seed: int = 0
    point_source: Literal["fk", "xyz"] = "fk"
    combination: bool = False  # also run on all files together (the paper's Combination)
    only_combination: bool = False  # run on the files together only
    threads: int = 0  # torch CPU threads (0: all cores)

    RANGES: ClassVar[dict[str, Range]] = {
        "epochs": at_least(1), "height": at_least(16, "px"), "width": at_least(16, "px"),
        "batch_size": at_least(1), "lr": positive(),
    }


PAPER: dict[str, Any] = {"epochs": 50, "height": 240, "width": 320, "max_samples": 0, "lr": 5e-5,
         "batch_size": 32}  # --paper: the paper's protocol on all samples


def run(cfg: ProtocolConfig, data_paths: list[str], out: Path, plot: Path | None = None) -> str:
    """Train every model and seed of ``cfg`` on each dataset; write the run directories,
    ``OUT/summary.json`` and ``OUT/summary.md`` (rewritten after every run); the markdown."""
    out.mkdir(parents=True, exist_ok=True)
    protocol = (f"{cfg.epochs} epochs, {cfg.height}x{cfg.width}, batch {cfg.batch_size}, "
                f"Adam lr {cfg.lr:g} wd 1.5e-4, split seed {cfg.split_seed} (80/20, val 10% of "
                f"train, selection on val F1), subset {cfg.max_samples or 'all'}, "
                f"seeds {list(cfg.seeds)}")
    results: list[dict[str, Any]] = []
    summary_path = out / "summary.json"
    data = DataConfig(height=cfg.height, width=cfg.width, point_source=cfg.point_source,
                      cache=True)
    jobs: list[tuple[str, list[str]]] = [] if cfg.only_combination else [
        (Path(p).stem, [p]) for p in data_paths]
    if cfg.combination or cfg.only_combination:
        jobs.append(("combination", list(data_paths)))
    opened: dict[str, F2FDataset] = {}  # one decoded cache per file, shared by all jobs
    for name, paths in jobs:
        for p in paths:
            if p not in opened:
                opened[p] = F2FDataset(p, data)
        parts = [opened[p] for p in paths]
        ds: F2FDataset | ConcatF2F = parts[0] if len(parts) == 1 else ConcatF2F(parts)
        path = str(ds.path)
        for model in cfg.models:
            for seed in cfg.seeds:
                tcfg = TrainConfig(model=model, epochs=cfg.epochs, batch_size=cfg.batch_size,
                                   lr=cfg.lr,
                                   seed=seed, split_seed=cfg.split_seed,
                                   max_samples=cfg.max_samples, threads=cfg.threads,
                                   data=data)
                t0 = time.perf_counter()
                r = train(tcfg, path, out / name / f"{model}_s{seed}", progress=False,
                          dataset=ds)
                r.update(dataset=name, seconds=time.perf_counter() - t0,
                         config=dataclasses.asdict(tcfg))
                results.append(r)
                log.info("%s %s seed %d: F1 %.4f (%.0f s)", name, model, seed, r["f1"],
                         r["seconds"])
                summary = summarize(results)
                summary_path.write_text(jsonio.dumps({"protocol": protocol, "summary": summary,
                                                    "runs": results}, indent=2, default=str))
                (out / "summary.md").write_text(to_markdown(summary, protocol) + "\n")
    for d in opened.values():
        d.close()
    if plot is not None:
        plot_summary(summarize(results), protocol, plot)
    return to_markdown(summarize(results), protocol)
