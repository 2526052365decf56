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
import csv
import dataclasses
import json
import logging
import math
import os
import time
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset
from tqdm import tqdm

from f2f.errors import InvalidParameterError
from learn import constants as C
from learn.checkpoint import save_checkpoint
from learn.dataset import (
    ConcatF2F,
    DataConfig,
    F2FDataset,
    collate,
    file_sha256,
    joined_path,
    open_dataset,
    split_indices,
)
from learn.metrics import best_f1_threshold, binary_metrics, by_outcome, format_table
from learn.models.aead import AEAD
from learn.models.base import FailurePredictor, inputs_from_batch
from learn.models.registry import MODEL_NAMES, build_model, entry
from sim.config import apply_overrides, to_dict

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run. Defaults are the paper's protocol (NOTES, Sec. III-B)."""

    model: str = "mfp"
    epochs: int = 50
    batch_size: int = 32
    lr: float = 5e-5
    weight_decay: float = 1.5e-4
    seed: int = 0  # initialization and batch order
    split_seed: int = 0  # train/val/test split (fixed across models and seeds)
    test_frac: float = 0.2
    val_frac: float = 0.1
    max_samples: int = 0  # 0: all; else a stratified subset drawn with split_seed
    num_workers: int = 0
    threads: int = 0  # torch CPU threads; 0: all cores
    device: str = "auto"
    # AEAD threshold rule. two_sided (default): measured ROC AUC 1.0 on sim Blur and Noise,
    # where the paper's one-sided "quantile" rule scored 0.0 (faulty frames reconstruct
    # *better*: docs/models.md, AEAD on sim data); the paper's rule stays one option away.
    threshold: Literal["quantile", "max_f1", "two_sided"] = "two_sided"
    quantile: float = 0.99  # AEAD: quantile of validation clean errors
    data: DataConfig = DataConfig()
    model_fields: tuple[tuple[str, Any], ...] = ()  # extra model config fields (--set model.x=)


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise InvalidParameterError(f"device {name!r} asked for but CUDA is not available; "
                                    "use --device cpu or auto")
    return torch.device(name)


def set_threads(n: int) -> None:
    torch.set_num_threads(n if n > 0 else (os.cpu_count() or 1))


def model_fields(cfg: TrainConfig) -> dict[str, Any]:
    """The model config fields implied by the data config, plus the user's overrides."""
    fields: dict[str, Any] = {"height": cfg.data.height, "width": cfg.data.width,
                              "n_waypoints": cfg.data.n_waypoints}
    user = dict(cfg.model_fields)
    cfg_cls = entry(cfg.model).cls.config_cls  # type: ignore[attr-defined]
    valid = {f.name for f in dataclasses.fields(cfg_cls)}
    unknown = sorted(set(user) - valid)
    if unknown:
        raise InvalidParameterError(
            f"model {cfg.model!r} has no config field(s) {unknown}; valid: {sorted(valid)}")
    fields.update(user)
    return fields


def subset_indices(labels: np.ndarray, n: int, seed: int) -> np.ndarray:
    """A stratified subset of ``n`` sample indices (all when n <= 0 or n >= len)."""
    if n <= 0 or n >= len(labels):
        return np.arange(len(labels))
    rng = np.random.default_rng(seed + 7919)
    out = []
    for cls in (False, True):
        idx = np.flatnonzero(labels == cls)
        k = int(round(n * len(idx) / len(labels)))
        out.append(rng.choice(idx, size=min(k, len(idx)), replace=False))
    return np.sort(np.concatenate(out))


def make_split(ds: F2FDataset | ConcatF2F, cfg: TrainConfig) -> dict[str, np.ndarray]:
    """Train/val/test indices into ``ds`` (after the optional subset)."""
    base = subset_indices(ds.labels, cfg.max_samples, cfg.split_seed)
    sp = split_indices(ds.labels[base], cfg.split_seed, cfg.test_frac, cfg.val_frac)
    return {"train": base[sp.train], "val": base[sp.val], "test": base[sp.test]}


def loader(ds: F2FDataset | ConcatF2F, idx: np.ndarray, cfg: TrainConfig, shuffle: bool,
           gen: torch.Generator | None = None) -> DataLoader[dict[str, torch.Tensor]]:
    return DataLoader(Subset(ds, idx.tolist()), batch_size=cfg.batch_size, shuffle=shuffle,
                      num_workers=cfg.num_workers, collate_fn=collate, generator=gen,
                      persistent_workers=cfg.num_workers > 0)


def _to(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


@torch.no_grad()
def predict_scores(model: FailurePredictor, dl: DataLoader[dict[str, torch.Tensor]],
                   device: torch.device) -> tuple[np.ndarray, np.ndarray, float]:
    """(labels, failure probabilities, mean BCE loss) over a loader, model in eval mode."""
    model.eval()
    ys, ps, loss_sum, n = [], [], 0.0, 0
    for batch in dl:
        batch = _to(batch, device)
        logits = model(*inputs_from_batch(batch))
        y = batch[C.KEY_LABEL]
        loss_sum += float(torch.nn.functional.binary_cross_entropy_with_logits(
            logits, y, reduction="sum"))
        n += len(y)
        ys.append(y.cpu().numpy())
        ps.append(torch.sigmoid(logits).cpu().numpy())
    if not ys:
        return np.zeros(0), np.zeros(0), math.nan
    return np.concatenate(ys), np.concatenate(ps), loss_sum / max(n, 1)


@torch.no_grad()
def aead_scores(model: AEAD, dl: DataLoader[dict[str, torch.Tensor]],
                device: torch.device) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(clean-frame, faulty-frame anomaly scores, is_faulty flags) over a loader: the
    reconstruction errors, or their log-deviations once a two-sided rule is calibrated."""
    model.eval()
    clean, faulty, flags = [], [], []
    for batch in dl:
        batch = _to(batch, device)
        clean.append(model.anomaly_score(batch[C.KEY_CLEAN]).cpu().numpy())
        faulty.append(model.anomaly_score(batch[C.KEY_RGB]).cpu().numpy())
        flags.append(batch[C.KEY_FAULTY].cpu().numpy())
    cat = (lambda a: np.concatenate(a) if a else np.zeros(0))  # noqa: E731
    return cat(clean), cat(faulty), cat(flags).astype(bool)


def aead_frames(clean: np.ndarray, faulty: np.ndarray, flags: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Labels and scores of the anomaly task: every clean frame (0) and every frame that a
    fault was applied to (1); faulty_rgb of fault-free samples equals the clean frame."""
    y = np.concatenate([np.zeros(len(clean)), np.ones(int(flags.sum()))])
    s = np.concatenate([clean, faulty[flags]])
    return y, s


class _CSV:
    def __init__(self, path: Path, fields: list[str]) -> None:
        self.path, self.fields = path, fields
        with open(path, "w", newline="") as f:
            csv.DictWriter(f, fields).writeheader()

    def write(self, row: dict[str, Any]) -> None:
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, self.fields).writerow({k: row.get(k, "") for k in self.fields})


def train(cfg: TrainConfig, data_path: str | os.PathLike[str], out: str | os.PathLike[str],
          progress: bool = True, dataset: F2FDataset | ConcatF2F | None = None
          ) -> dict[str, Any]:
    """Train, select on validation, test once. Returns the test metrics dict.

    ``dataset``: an already open dataset of ``data_path`` built with ``cfg.data`` (lets a
    driver share one in-memory cache across runs); built here when None.
    """
    e = entry(cfg.model)
    if e.kind == "anomaly" and not cfg.data.with_clean:
        cfg = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, with_clean=True))
    set_threads(cfg.threads)
    device = resolve_device(cfg.device)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    if dataset is not None and dataclasses.replace(dataset.config, cache=False) != \
            dataclasses.replace(cfg.data, cache=False):
        raise InvalidParameterError("the dataset passed to train() has another DataConfig")
    ds: F2FDataset | ConcatF2F = (dataset if dataset is not None
                                  else open_dataset(data_path, cfg.data))
    split = make_split(ds, cfg)
    if len(split["train"]) == 0 or len(split["val"]) == 0 or len(split["test"]) == 0:
        raise InvalidParameterError(f"split too small: { {k: len(v) for k, v in split.items()} }"
                                    "; use more samples")
    t0 = time.perf_counter()
    sha = file_sha256(data_path)
    log.info("data %s: %d samples (%d failures), sha256 %s.. (%.1fs); split %s", data_path,
             len(ds), int(ds.labels.sum()), sha[:12], time.perf_counter() - t0,
             {k: len(v) for k, v in split.items()})
    model = build_model(cfg.model, model_fields(cfg)).to(device)
    model = model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    gen = torch.Generator().manual_seed(cfg.seed)
    dl_train = loader(ds, split["train"], cfg, True, gen)
    dl_val = loader(ds, split["val"], cfg, False)
    dl_test = loader(ds, split["test"], cfg, False)
    cfg_dict = to_dict(cfg)
    anomaly = e.kind == "anomaly"
    fields = (["epoch", "train_loss", "val_loss", "val_auc", "seconds"] if anomaly else
              ["epoch", "train_loss", "val_loss", "val_precision", "val_recall", "val_f1",
               "val_roc_auc", "val_pr_auc", "seconds"])
    table = _CSV(out / "metrics.csv", fields)
    best: tuple[float, float] | None = None
    best_epoch = -1
    extra: dict[str, Any] = {"split": {k: v.tolist() for k, v in split.items()}}
    for epoch in range(1, cfg.epochs + 1):
        t_ep = time.perf_counter()
        model.train()
        tot, n = 0.0, 0
        bar = tqdm(dl_train, desc=f"{cfg.model} epoch {epoch}/{cfg.epochs}", leave=False,
                   disable=not progress, unit="batch")
        for batch in bar:
            batch = _to(batch, device)
            if anomaly:
                loss = model.loss(batch[C.KEY_CLEAN])  # type: ignore[operator]
            else:
                loss, _ = model.loss(batch)  # type: ignore[operator]
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            k = len(batch[C.KEY_LABEL])
            tot += float(loss.detach()) * k
            n += k
            bar.set_postfix(loss=f"{tot / n:.4f}")
        row: dict[str, Any] = {"epoch": epoch, "train_loss": tot / max(n, 1)}
        if anomaly:
            clean, faulty, flags = aead_scores(model, dl_val, device)  # type: ignore[arg-type]
            y, s = aead_frames(clean, faulty, flags)
            row["val_loss"] = float(clean.mean())
            row["val_auc"] = binary_metrics(y, s)["roc_auc"]
            key = (-row["val_loss"], 0.0)
        else:
            yv, pv, lv = predict_scores(model, dl_val, device)  # type: ignore[arg-type]
            m = binary_metrics(yv, pv)
            row.update(val_loss=lv, val_precision=m["precision"], val_recall=m["recall"],
                       val_f1=m["f1"], val_roc_auc=m["roc_auc"], val_pr_auc=m["pr_auc"])
            key = (m["f1"], -lv)
        row["seconds"] = time.perf_counter() - t_ep
        table.write(row)
        log.info("epoch %d: %s", epoch, {k: round(v, 4) if isinstance(v, float) else v
                                         for k, v in row.items()})
        if best is None or key > best:
            best, best_epoch = key, epoch
            extra.update(selected_epoch=epoch, val=row)
            save_checkpoint(out, model, cfg.model, cfg_dict, sha, extra)
    from learn.checkpoint import load_checkpoint

    ck = load_checkpoint(out, map_location=device)
    model = ck.model
    if anomaly:
        assert isinstance(model, AEAD)
        clean_v, faulty_v, flags_v = aead_scores(model, dl_val, device)
        if cfg.threshold == "two_sided":
            model.center.fill_(float(np.median(np.log(np.maximum(clean_v, 1e-12)))))
            dev_v = model.to_anomaly(torch.from_numpy(clean_v)).numpy()
            thr = float(np.quantile(dev_v, cfg.quantile))
        elif cfg.threshold == "quantile":
            thr = float(np.quantile(clean_v, cfg.quantile))
        else:
            thr = best_f1_threshold(*aead_frames(clean_v, faulty_v, flags_v))
        model.threshold.fill_(thr)
        extra.update(threshold=thr, threshold_rule=cfg.threshold)
        save_checkpoint(out, model, cfg.model, cfg_dict, sha, extra)
        clean_t, faulty_t, flags_t = aead_scores(model, dl_test, device)
        result = binary_metrics(*aead_frames(clean_t, faulty_t, flags_t), threshold=thr)
        result["threshold_rule"] = cfg.threshold
        result["task"] = "anomaly detection: faulty vs clean frames"
    else:
        yt, pt, lt = predict_scores(model, dl_test, device)  # type: ignore[arg-type]
        result = binary_metrics(yt, pt)
        t_idx = np.asarray(split["test"], dtype=np.int64)
        result["by_outcome"] = by_outcome(pt, ds.outcomes[t_idx], ds.failure_clean[t_idx])
        result["test_loss"] = lt
        result["task"] = "failure prediction"
    result.update(model=cfg.model, data=str(data_path), data_sha256=sha,
                  selected_epoch=best_epoch, seed=cfg.seed, split_seed=cfg.split_seed,
                  epochs=cfg.epochs, height=cfg.data.height, width=cfg.data.width,
                  n_train=len(split["train"]), n_val=len(split["val"]),
                  n_test=len(split["test"]))
    (out / "test_metrics.json").write_text(json.dumps(result, indent=2))
    if dataset is None:
        ds.close()
    return result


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
    cfg = config_from_args(args)
    data = joined_path(args.data)
    result = train(cfg, data, args.out, progress=not args.no_progress)
    print(format_table(result, f"{cfg.model} on {data}: test split "
                               f"(epoch {result['selected_epoch']} selected on validation)"))
    print(json.dumps({k: result[k] for k in ("precision", "recall", "f1", "roc_auc", "pr_auc",
                                             "confusion_matrix")}))
    return 0
