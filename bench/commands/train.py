"""Train a failure predictor or the AEAD anomaly detector on an f2f dataset.

Examples::

    f2f train --model mfp --data combination.h5 --out runs/mfp            # the paper's protocol
    f2f train --model fino --data blur.h5 --out runs/fino_s1 --seed 1
    f2f train --model mfp --data blur.h5 --out runs/q --epochs 8 --height 120 --width 160
    f2f train --model aead --data combination.h5 --out runs/aead --threshold max_f1
    f2f train --model mfp --data blur.h5 --out runs/x --set model.dropout=0.3

Protocol: the samples are split 80/20 into train/test (stratified by label, seeded by
``--split-seed``, the same split for every model and training seed), and ``--val-frac`` of
train is held out as validation. BCE loss (plus each model's own terms), Adam with the
paper's defaults (lr 5e-5, weight decay 1.5e-4, batch 32, 50 epochs). The epoch kept is the
one with the best validation F1 (ties: lower validation loss); the test split is used once,
after training, and never for any choice. Writes ``OUT/model.pt`` (the kept epoch's
weights, full config, data hash, split), ``OUT/metrics.csv`` (per epoch) and
``OUT/test_metrics.json``.

AEAD: trained on clean frames of the train split only (pixel MSE); the kept epoch has the
lowest validation reconstruction loss. Anomaly threshold, from validation data only:
``--threshold two_sided`` (default, needs no faulty data) flags a frame whose log
reconstruction error is unusually high *or low* (``--quantile`` of |log error - median|
over clean validation frames); ``quantile`` is the paper's one-sided rule (the
``--quantile`` of clean validation errors); ``max_f1`` the best-F1 threshold on validation
faulty-vs-clean frames.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from f2f import jsonio
from f2f.paths import input_file, output_dir
from learn.dataset import DataConfig, joined_path
from learn.metrics import format_table
from learn.models.registry import MODEL_NAMES
from learn.train import TrainConfig, train
from sim.config import apply_overrides


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = TrainConfig()
    parser.add_argument("--model", required=True, choices=MODEL_NAMES)
    parser.add_argument("--data", required=True, nargs="+",
                        help="f2f HDF5 dataset; several files train on them together "
                             "(the paper's Combination = Blur + Noise)")
    parser.add_argument("--out", required=True, help="run directory (model.pt, metrics.csv)")
    parser.add_argument("--epochs", type=int, default=d.epochs)
    parser.add_argument("--batch-size", type=int, default=d.batch_size)
    parser.add_argument("--lr", type=float, default=d.lr)
    parser.add_argument("--weight-decay", type=float, default=d.weight_decay)
    parser.add_argument("--seed", type=int, default=d.seed, help="init and batch order")
    parser.add_argument("--split-seed", type=int, default=d.split_seed)
    parser.add_argument("--val-frac", type=float, default=d.val_frac)
    parser.add_argument("--test-frac", type=float, default=d.test_frac)
    parser.add_argument("--max-samples", type=int, default=d.max_samples,
                        help="stratified subset size (0: all)")
    parser.add_argument("--height", type=int, default=d.data.height)
    parser.add_argument("--width", type=int, default=d.data.width)
    parser.add_argument("--n-waypoints", type=int, default=d.data.n_waypoints)
    parser.add_argument("--point-source", choices=["fk", "xyz"], default=d.data.point_source)
    parser.add_argument("--cache", action="store_true", help="keep decoded samples in RAM")
    parser.add_argument("--num-workers", type=int, default=d.num_workers)
    parser.add_argument("--threads", type=int, default=d.threads, help="0: all cores")
    parser.add_argument("--device", default=d.device, help="auto, cpu, cuda, cuda:1 ...")
    parser.add_argument("--threshold", choices=["quantile", "max_f1", "two_sided"],
                        default=d.threshold,
                        help="AEAD threshold rule on validation data (two_sided: also flags "
                             "frames reconstructed unusually well, e.g. blur)")
    parser.add_argument("--quantile", type=float, default=d.quantile)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config field, e.g. model.dropout=0.3 or data.cache=true")
    parser.add_argument("--no-progress", action="store_true")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    data = DataConfig(height=args.height, width=args.width, n_waypoints=args.n_waypoints,
                      point_source=args.point_source, cache=args.cache)
    model_sets = [s for s in args.set if s.startswith("model.")]
    other = [s for s in args.set if not s.startswith("model.")]
    mf: list[tuple[str, Any]] = []
    for s in model_sets:
        k, _, v = s[len("model."):].partition("=")
        try:
            val: Any = json.loads(v)
        except json.JSONDecodeError:
            val = v
        mf.append((k, tuple(val) if isinstance(val, list) else val))
    cfg = TrainConfig(model=args.model, epochs=args.epochs, batch_size=args.batch_size,
                      lr=args.lr, weight_decay=args.weight_decay, seed=args.seed,
                      split_seed=args.split_seed, val_frac=args.val_frac,
                      test_frac=args.test_frac, max_samples=args.max_samples,
                      num_workers=args.num_workers, threads=args.threads, device=args.device,
                      threshold=args.threshold, quantile=args.quantile, data=data,
                      model_fields=tuple(mf))
    return apply_overrides(cfg, other)


def main(args: argparse.Namespace) -> int:
    for path in args.data:
        input_file(path, "--data")
    output_dir(args.out, "--out")
    cfg = config_from_args(args)
    data = joined_path(args.data)
    result = train(cfg, data, args.out, progress=not args.no_progress)
    print(format_table(result, f"{cfg.model} on {data}: test split "
                               f"(epoch {result['selected_epoch']} selected on validation)"))
    print(jsonio.dumps({k: result[k] for k in ("precision", "recall", "f1", "roc_auc", "pr_auc",
                                             "confusion_matrix")}))
    return 0
