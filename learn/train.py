"""The training loop of a failure predictor or the AEAD anomaly detector (``f2f train``:
:mod:`bench.commands.train`).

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

import csv
import dataclasses
import json
import logging
import os
import time
from pathlib import Path
from typing import Any, ClassVar, Literal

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
    open_dataset,
    split_indices,
)
from learn.metrics import best_f1_threshold, binary_metrics, by_outcome
from learn.models.aead import AEAD
from learn.models.registry import build_model, entry
from learn.scores import (
    aead_frames,
    aead_scores,
    check_device,
    predict_scores,
    resolve_device,
    set_threads,
    to_device,
)
from sim.config import (
    ANY,
    Checked,
    ConfigValueError,
    Range,
    at_least,
    between,
    positive,
    to_dict,
)

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class TrainConfig(Checked):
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

    RANGES: ClassVar[dict[str, Range]] = {
        "epochs": at_least(1), "batch_size": at_least(1), "lr": positive(),
        "test_frac": between(0, 1, low_open=True, high_open=True),
        "val_frac": between(0, 1, low_open=True, high_open=True),
        "quantile": between(0, 1, low_open=True, high_open=True),
        "model_fields": ANY,  # each model's own config checks its values
    }

    def check(self) -> None:
        check_device(self.device, owner="TrainConfig")
        if self.test_frac + self.val_frac >= 1:
            raise ConfigValueError("val_frac", self.val_frac,
                                   f"test_frac + val_frac < 1 (test_frac is {self.test_frac})",
                                   owner="TrainConfig")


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
    out.mkdir(parents=True, exist_ok=True)  # once the data opened and split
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
            batch = to_device(batch, device)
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
