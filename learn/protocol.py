"""Run one training protocol for several models, datasets and seeds; summarize F1.

Examples::

    python -m learn.protocol --data blur.h5 noise.h5 combination.h5 --out runs/cpu \\
        --models mfp fino paad cui --seeds 0 1 2 --epochs 6 --height 60 --width 80
    python -m learn.protocol --data combination.h5 --out runs/paper --paper   # 50 epochs,
                                                                              # 240x320
    python -m learn.protocol --merge runs/a runs/b --out runs/all   # one table of both

Every model gets the same protocol (split, epochs, resolution, subset, optimizer) and the
split is the same for all (``--split-seed``); only the training seed changes across
``--seeds``. One process keeps each dataset's decoded samples in memory for all its runs.
Writes ``OUT/<dataset>/<model>_s<seed>/`` run directories, ``OUT/summary.json`` and
``OUT/summary.md`` (test precision, recall and F1, mean and std over seeds).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import statistics
import time
from pathlib import Path
from typing import Any

from learn.dataset import ConcatF2F, DataConfig, F2FDataset
from learn.models.registry import MODEL_NAMES
from learn.train import TrainConfig, train
from sim.errors import InvalidParameterError

log = logging.getLogger(__name__)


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
                v = [float(r[k]) for r in rs]
                s[f"{k}_mean"] = statistics.fmean(v)
                s[f"{k}_std"] = statistics.stdev(v) if len(v) > 1 else 0.0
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
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", nargs="+", help="f2f HDF5 files, one dataset each")
    parser.add_argument("--out", required=True)
    parser.add_argument("--models", nargs="+", default=["mfp", "fino", "paad", "cui"],
                        choices=MODEL_NAMES)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--epochs", type=int, default=50)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--max-samples", type=int, default=0)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--lr", type=float, default=5e-5, help="Adam lr (paper: 5e-5)")
    parser.add_argument("--split-seed", type=int, default=0)
    parser.add_argument("--point-source", choices=["fk", "xyz"], default="fk")
    parser.add_argument("--combination", action="store_true",
                        help="also run on all --data files together (the paper's Combination)")
    parser.add_argument("--only-combination", action="store_true",
                        help="run on the files together only")
    parser.add_argument("--threads", type=int, default=0,
                        help="torch CPU threads (0: all cores; 1 is faster on a busy machine)")
    parser.add_argument("--merge", nargs="+", metavar="RUN_DIR",
                        help="only merge the summary.json of these protocol outputs (e.g. one "
                             "per process) into --out; trains nothing")
    parser.add_argument("--paper", action="store_true",
                        help="the paper's protocol: 50 epochs at 240x320 on all samples")


def merge(dirs: list[str], out: Path) -> str:
    """Merge protocol outputs (same protocol, disjoint runs) into ``out``; the markdown."""
    runs: list[dict[str, Any]] = []
    protocols = set()
    for d in dirs:
        p = Path(d) / "summary.json"
        if not p.is_file():
            raise InvalidParameterError(f"{p} not found: pass directories written by "
                                        "python -m learn.protocol --out DIR")
        doc = json.loads(p.read_text())
        protocols.add(doc["protocol"].split(", seeds")[0])
        runs += doc["runs"]
    if len(protocols) != 1:
        raise InvalidParameterError(f"these outputs ran different protocols: {sorted(protocols)}")
    seeds = sorted({int(r["config"]["seed"]) for r in runs})
    protocol = f"{protocols.pop()}, seeds {seeds}"
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(runs)
    (out / "summary.json").write_text(json.dumps({"protocol": protocol, "summary": summary,
                                                  "runs": runs}, indent=2, default=str))
    md = to_markdown(summary, protocol)
    (out / "summary.md").write_text(md + "\n")
    return md


def main(args: argparse.Namespace) -> int:
    if args.merge:
        print(merge(args.merge, Path(args.out)))
        return 0
    if not args.data:
        raise InvalidParameterError("--data FILE [FILE ...] is required (or --merge DIR ...)")
    if args.paper:
        args.epochs, args.height, args.width, args.max_samples = 50, 240, 320, 0
        args.lr, args.batch_size = 5e-5, 32
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    protocol = (f"{args.epochs} epochs, {args.height}x{args.width}, batch {args.batch_size}, "
                f"Adam lr {args.lr:g} wd 1.5e-4, split seed {args.split_seed} (80/20, val 10% of "
                f"train, selection on val F1), subset {args.max_samples or 'all'}, "
                f"seeds {args.seeds}")
    results: list[dict[str, Any]] = []
    summary_path = out / "summary.json"
    data = DataConfig(height=args.height, width=args.width, point_source=args.point_source,
                      cache=True)
    jobs: list[tuple[str, list[str]]] = [] if args.only_combination else [
        (Path(p).stem, [p]) for p in args.data]
    if args.combination or args.only_combination:
        jobs.append(("combination", list(args.data)))
    opened: dict[str, F2FDataset] = {}  # one decoded cache per file, shared by all jobs
    for name, paths in jobs:
        for p in paths:
            if p not in opened:
                opened[p] = F2FDataset(p, data)
        parts = [opened[p] for p in paths]
        ds: F2FDataset | ConcatF2F = parts[0] if len(parts) == 1 else ConcatF2F(parts)
        path = str(ds.path)
        for model in args.models:
            for seed in args.seeds:
                cfg = TrainConfig(model=model, epochs=args.epochs, batch_size=args.batch_size,
                                  lr=args.lr,
                                  seed=seed, split_seed=args.split_seed,
                                  max_samples=args.max_samples, threads=args.threads,
                                  data=data)
                t0 = time.perf_counter()
                r = train(cfg, path, out / name / f"{model}_s{seed}", progress=False,
                          dataset=ds)
                r.update(dataset=name, seconds=time.perf_counter() - t0,
                         config=dataclasses.asdict(cfg))
                results.append(r)
                log.info("%s %s seed %d: F1 %.4f (%.0f s)", name, model, seed, r["f1"],
                         r["seconds"])
                summary = summarize(results)
                summary_path.write_text(json.dumps({"protocol": protocol, "summary": summary,
                                                    "runs": results}, indent=2, default=str))
                (out / "summary.md").write_text(to_markdown(summary, protocol) + "\n")
    for d in opened.values():
        d.close()
    print(to_markdown(summarize(results), protocol))
    return 0


if __name__ == "__main__":
    import sys

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    sys.exit(main(p.parse_args()))
