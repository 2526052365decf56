"""The training loop of a failure predictor or the AEAD anomaly detector (``f2f train``:
:mod:`bench.commands.train`).

Protocol: the samples are split 80/20 into train/test (stratified by label, seeded by
``--split-seed``, the same split for every model and training seed), and ``--val-frac`` of
train is held out as validation. BCE loss (plus each model's own terms), Adam with the
paper's defaults (lr 5e-5, weight decay 1.5e-4, batch 32, 50 epochs). The epoch kept is the
one with the best validation F1 (ties: lower validation loss); the test split is used once,
after training, and never for any choice. ``fold`` >= 0 replaces the 80/20 split by fold
``fold`` of a stratified ``n_folds``-fold split (:func:`learn.dataset.kfold_split`; the
folds' test sets are disjoint). Writes ``OUT/model.pt`` (the kept epoch's weights, full
config, data hash, split), ``OUT/metrics.csv`` (per epoch), ``OUT/test_metrics.json`` and
``OUT/predictions.npz`` (validation and test rows, labels and scores, and the F1-best
validation threshold: what a benchmark pools across runs).

A model whose registry entry names a ``pretrained_by`` model (``paad_frozen``) starts from
the run directory ``init_from`` of that model, which must have been trained on the same
split. ``amp="bf16"`` runs the training forward and backward passes under bf16 autocast
(CPU); validation and test are always computed in float32.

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
import logging
import os
import time
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
import torch
from torch.utils.data import DataLoader, Subset
from tqdm import tqdm

from datagen import splits
from f2f import jsonio
from f2f.errors import InvalidParameterError
from learn import constants as C
from learn.checkpoint import save_checkpoint
from learn.dataset import (
    ConcatF2F,
    DataConfig,
    F2FDataset,
    collate,
    file_sha256,
    kfold_split,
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
    # train/val/test split (fixed across models and seeds); the defaults are the split
    # every generated file stores in /mask (datagen.splits, one definition)
    split_seed: int = splits.DEFAULT_SEED
    test_frac: float = splits.DEFAULT_TEST_FRAC
    val_frac: float = splits.DEFAULT_VAL_FRAC
    max_samples: int = 0  # 0: all; else a stratified subset drawn with split_seed
    fold: int = -1  # -1: the 80/20 split; k >= 0: fold k of an n_folds split (split_seed)
    n_folds: int = 5
    amp: Literal["off", "bf16"] = "off"  # autocast of the training passes
    init_from: str = ""  # run directory of the pretrained_by model (paad_frozen)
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
        "fold": at_least(-1), "n_folds": at_least(2),
        "model_fields": ANY,  # each model's own config checks its values
    }

    def check(self) -> None:
        check_device(self.device, owner="TrainConfig")
        if self.fold >= self.n_folds:
            raise ConfigValueError("fold", self.fold, f"-1 or 0 .. n_folds - 1 (n_folds is "
                                   f"{self.n_folds})", owner="TrainConfig")
        if self.test_frac + self.val_frac >= 1:
            raise ConfigValueError("val_frac", self.val_frac,
                                   f"test_frac + val_frac < 1 (test_frac is {self.test_frac})",
                                   owner="TrainConfig")


def model_fields(cfg: TrainConfig, n_train: int = 0) -> dict[str, Any]:
    """The model config fields implied by the data config and the training split (models
    take what they have a field for: PAAD's loss weight needs the batches per epoch), plus
    the user's overrides."""
    fields: dict[str, Any] = {"height": cfg.data.height, "width": cfg.data.width,
                              "n_waypoints": cfg.data.n_waypoints}
    if n_train > 0:
        fields["n_train_batches"] = -(-n_train // cfg.batch_size)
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
    if cfg.fold >= 0:
        sp = kfold_split(ds.labels[base], cfg.fold, cfg.n_folds, cfg.split_seed, cfg.val_frac)
    else:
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
    model = build_model(cfg.model, model_fields(cfg, len(split["train"])))
    if e.pretrained_by or cfg.init_from:
        init_from_run(model, cfg, e.pretrained_by, split)
    model = model.to(device).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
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
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=cfg.amp == "bf16"):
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
        preds = {"val": (split["val"], *aead_frames(clean_v, faulty_v, flags_v), flags_v),
                 "test": (split["test"], *aead_frames(clean_t, faulty_t, flags_t), flags_t)}
        write_predictions(out, {k: (frame_rows(i, f), y, s) for k, (i, y, s, f) in
                                preds.items()}, thr)
    else:
        yt, pt, lt = predict_scores(model, dl_test, device)  # type: ignore[arg-type]
        yv, pv, _ = predict_scores(model, dl_val, device)  # type: ignore[arg-type]
        thr = best_f1_threshold(yv, pv)
        write_predictions(out, {"val": (split["val"], yv, pv), "test": (split["test"], yt, pt)},
                          thr)
        result = binary_metrics(yt, pt)
        result["val_threshold"] = thr
        result["f1_at_val_threshold"] = binary_metrics(yt, pt, threshold=thr)["f1"]
        t_idx = np.asarray(split["test"], dtype=np.int64)
        result["by_outcome"] = by_outcome(pt, ds.outcomes[t_idx], ds.failure_clean[t_idx])
        result["test_loss"] = lt
        result["task"] = "failure prediction"
    result.update(model=cfg.model, data=str(data_path), data_sha256=sha,
                  selected_epoch=best_epoch, seed=cfg.seed, split_seed=cfg.split_seed,
                  epochs=cfg.epochs, height=cfg.data.height, width=cfg.data.width,
                  n_train=len(split["train"]), n_val=len(split["val"]),
                  n_test=len(split["test"]), config=cfg_dict)
    (out / "test_metrics.json").write_text(jsonio.dumps(result, indent=2))
    if dataset is None:
        ds.close()
    return result


def frame_rows(rows: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """The dataset row of every frame of :func:`learn.scores.aead_frames` (the clean frame
    of each row, then the faulty frame of each faulted row)."""
    rows = np.asarray(rows, dtype=np.int64)
    return np.concatenate([rows, rows[np.asarray(flags, dtype=bool)]])


def write_predictions(out: Path, parts: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                      threshold: float) -> None:
    """``OUT/predictions.npz``: ``<part>_index`` (dataset rows), ``<part>_label`` and
    ``<part>_prob`` (failure probability; the AEAD's anomaly score) for val and test, and
    ``val_threshold`` (the F1-best threshold on validation; the AEAD's calibrated one)."""
    arrays: dict[str, np.ndarray] = {"val_threshold": np.asarray(threshold, dtype=np.float64)}
    for part, (idx, y, score) in parts.items():
        arrays[f"{part}_index"] = np.asarray(idx, dtype=np.int64)
        arrays[f"{part}_label"] = np.asarray(y, dtype=np.int8)
        arrays[f"{part}_prob"] = np.asarray(score, dtype=np.float64)
    tmp = out / "predictions.tmp.npz"
    np.savez_compressed(tmp, **arrays)  # type: ignore[arg-type]
    os.replace(tmp, out / "predictions.npz")


def init_from_run(model: torch.nn.Module, cfg: TrainConfig, pretrained_by: str,
                  split: dict[str, np.ndarray]) -> None:
    """Load the pretrained part of ``model`` from ``cfg.init_from`` (a run directory of the
    ``pretrained_by`` model on the same split).

    Raises:
        InvalidParameterError: no or a foreign run, or one trained on another split.
    """
    from learn.checkpoint import load_checkpoint

    if not pretrained_by:
        raise InvalidParameterError(f"model {cfg.model!r} takes no pretrained weights; drop "
                                    "init_from")
    if not cfg.init_from:
        raise InvalidParameterError(
            f"model {cfg.model!r} starts from a trained {pretrained_by!r}: train that first "
            f"on the same split and pass its run directory as init_from")
    ck = load_checkpoint(cfg.init_from)
    if ck.name != pretrained_by:
        raise InvalidParameterError(f"init_from {cfg.init_from!r} holds a {ck.name!r}, not "
                                    f"the {pretrained_by!r} that {cfg.model!r} needs")
    theirs = ck.extra.get("split", {})
    if any(list(theirs.get(k, [])) != split[k].tolist() for k in ("train", "val")):
        raise InvalidParameterError(
            f"init_from {cfg.init_from!r} was trained on another split; pretrain on the same "
            "data, fold and split seed")
    model.init_from(ck.model)  # type: ignore[operator]
