"""Evaluate a checkpoint on a dataset: metrics table + JSON, and inference timing.

Examples::

    f2f evaluate --checkpoint runs/mfp --data combination.h5
    f2f evaluate --checkpoint runs/mfp --data noise.h5 --split all --json noise_eval.json
    f2f evaluate --checkpoint runs/aead --data blur.h5 --timing-batches 0
    f2f evaluate --checkpoint runs/comb_mfp --data blur.h5 noise.h5   # Combination

On the file the model was trained on (same SHA-256), ``--split test`` (default) evaluates
the held-out test samples recorded in the checkpoint; on any other file every sample is
unseen and ``all`` is used. Failure predictors: precision, recall, F1, confusion matrix,
ROC AUC and PR AUC at probability 0.5, and the share flagged per ground-truth outcome
(recall of each failure kind, false-positive rate on successes, and recall on failures the
fault caused vs those that happen with the clean image too). AEAD: the same metrics for
faulty-vs-clean frames at its calibrated threshold. Timing follows the paper: the mean time
of one batch of 64 over 100 batches, on CPU and on CUDA when present
(``--timing-budget-s`` caps slow models and the report says how many batches were timed).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from f2f import jsonio
from f2f.errors import InvalidParameterError
from f2f.paths import input_file, output_file
from learn.checkpoint import load_checkpoint
from learn.dataset import joined_path
from learn.evaluate import evaluate, timing
from learn.metrics import format_table
from learn.scores import check_device, set_threads


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True, help="run directory with model.pt")
    parser.add_argument("--data", required=True, nargs="+",
                        help="f2f HDF5 dataset; several files are evaluated as one "
                             "(a Combination checkpoint on its Blur and Noise files)")
    parser.add_argument("--split", choices=["test", "val", "train", "all"], default="test")
    parser.add_argument("--json", help="write the result here (default: CHECKPOINT/eval.json)")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--threads", type=int, default=0, help="CPU threads; 0: all cores")
    parser.add_argument("--timing-batches", type=int, default=100,
                        help="batches of 64 to time (paper: 100); 0 skips timing")
    parser.add_argument("--timing-budget-s", type=float, default=120.0,
                        help="stop timing a device after this many seconds")


def main(args: argparse.Namespace) -> int:
    if args.json is not None:
        output_file(args.json, "--json", suffixes=(".json",), parent_must_exist=True)
    for path in args.data:
        input_file(path, "--data")
    if args.batch_size < 1:
        raise InvalidParameterError(f"--batch-size must be at least 1, got {args.batch_size}")
    if args.timing_batches < 0 or args.timing_budget_s <= 0:
        raise InvalidParameterError("--timing-batches must be >= 0 (0: no timing) and "
                                    "--timing-budget-s > 0")
    if args.threads < 0:
        raise InvalidParameterError(f"--threads must be >= 0 (0: all cores), got {args.threads}")
    check_device(args.device)
    set_threads(args.threads)
    args.data = joined_path(args.data)
    result = evaluate(args.checkpoint, args.data, args.split, args.batch_size, args.device)
    if args.timing_batches > 0:
        devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
        ck = load_checkpoint(args.checkpoint)
        result["inference"] = timing(ck.model, 64, args.timing_batches, args.timing_budget_s,
                                     devices)
    print(format_table(result, f"{result['model']} on {args.data} ({result['split']} split)"))
    for dev, t in result.get("inference", {}).items():
        print(f"  inference {dev:<9} {t['mean_ms']:.2f} ms per batch of 64 "
              f"(mean of {t['n_batches']}, median {t['median_ms']:.2f})")
    path = Path(args.json) if args.json else Path(args.checkpoint) / "eval.json"
    path.write_text(jsonio.dumps(result, indent=2))
    print(jsonio.dumps({k: result[k] for k in ("precision", "recall", "f1", "roc_auc", "pr_auc",
                                             "confusion_matrix")}))
    return 0
