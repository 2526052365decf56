"""Evaluate a checkpoint on a dataset: metrics and inference timing (``f2f evaluate``:
:mod:`bench.commands.evaluate`).

On the file the model was trained on (same SHA-256), split ``test`` evaluates the held-out
test samples recorded in the checkpoint; on any other file every sample is unseen and
``all`` is used. Timing follows the paper: the mean time of one batch of 64 over 100
batches, on CPU and on CUDA when present.
"""

from __future__ import annotations

import functools
import logging
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset

from learn.checkpoint import load_checkpoint
from learn.dataset import DataConfig, collate, file_sha256, open_dataset
from learn.metrics import binary_metrics, by_outcome
from learn.models.aead import AEAD
from learn.models.base import FailurePredictor, example_inputs
from learn.models.mfp import MFP
from learn.models.mfp_fast import FastMFP, channels_last
from learn.scores import (
    aead_frames,
    aead_scores,
    predict_scores,
    resolve_device,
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
