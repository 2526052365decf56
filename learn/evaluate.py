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
import functools
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from learn.checkpoint import load_checkpoint
from learn.dataset import DataConfig, collate, file_sha256, joined_path, open_dataset
from learn.metrics import binary_metrics, by_outcome, format_table
from learn.models.aead import AEAD
from learn.models.base import FailurePredictor, example_inputs
from learn.models.mfp import MFP
from learn.models.mfp_fast import FastMFP, channels_last
from learn.scores import (
    aead_frames,
    aead_scores,
    predict_scores,
    resolve_device,
    set_threads,
)
from learn.timing import time_batches
from sim.config import from_dict

log = logging.getLogger(__name__)


def data_config_of(train_config: dict[str, Any], with_clean: bool = False) -> DataConfig:
    cfg = from_dict(DataConfig, dict(train_config.get("data", {})))
    return DataConfig(height=cfg.height, width=cfg.width, n_waypoints=cfg.n_waypoints,
                      point_source=cfg.point_source, with_clean=with_clean or cfg.with_clean)


def timing(model: torch.nn.Module, batch_size: int, n_batches: int, budget_s: float | None,
           devices: list[str]) -> dict[str, Any]:
    """Inference ms per batch on each device (AEAD: reconstruction of the RGB batch)."""
    cfg: Any = model.config
    n_wp = getattr(cfg, "n_waypoints", 32)
    out: dict[str, Any] = {}
    for dev in devices:
        m = model.to(dev).eval()
        x = tuple(t.to(dev) for t in example_inputs(batch_size, cfg.height, cfg.width, n_wp))
        if isinstance(m, AEAD):
            out[dev] = time_batches(functools.partial(m, x[0]), n_batches, budget_s=budget_s,
                                    device=dev)
            continue
        out[dev] = time_batches(functools.partial(m, *x), n_batches, budget_s=budget_s,
                                device=dev)
        if isinstance(m, MFP) and dev == "cpu":
            fast = FastMFP(m)
            xc = tuple(channels_last(t) for t in x)
            out["cpu_fast"] = time_batches(functools.partial(fast, *xc), n_batches,
                                           budget_s=budget_s)
    model.to("cpu")
    return out


def evaluate(checkpoint: str, data: str, split: str = "test", batch_size: int = 64,
             device: str = "auto") -> dict[str, Any]:
    ck = load_checkpoint(checkpoint)
    dev = resolve_device(device)
    model = ck.model.to(dev)
    anomaly = isinstance(model, AEAD)
    ds = open_dataset(data, data_config_of(ck.train_config, with_clean=anomaly))
    sha = file_sha256(data)
    idx: np.ndarray
    if split != "all" and sha == ck.data_sha256:
        idx = np.asarray(ck.extra["split"][split], dtype=np.int64)
    else:
        if split != "all":
            log.warning("%s is not the training file of this checkpoint: evaluating all %d "
                        "samples (all unseen)", data, len(ds))
        split = "all"
        idx = np.arange(len(ds))
    dl = DataLoader(Subset(ds, idx.tolist()), batch_size=batch_size, collate_fn=collate)
    if anomaly:
        assert isinstance(model, AEAD)
        clean, faulty, flags = aead_scores(model, dl, dev)
        y, s = aead_frames(clean, faulty, flags)
        result = binary_metrics(y, s, threshold=float(model.threshold))
        result["task"] = "anomaly detection: faulty vs clean frames"
    else:
        assert isinstance(model, FailurePredictor)
        yt, pt, lt = predict_scores(model, dl, dev)
        result = binary_metrics(yt, pt)
        result.update(task="failure prediction", loss=lt,
                      by_outcome=by_outcome(pt, ds.outcomes[idx], ds.failure_clean[idx]))
    result.update(model=ck.name, checkpoint=str(checkpoint), data=str(data), split=split,
                  trained_on_this_file=sha == ck.data_sha256)
    ds.close()
    return result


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
    path.write_text(json.dumps(result, indent=2))
    print(json.dumps({k: result[k] for k in ("precision", "recall", "f1", "roc_auc", "pr_auc",
                                             "confusion_matrix")}))
    return 0
