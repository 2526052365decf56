"""Fit and evaluate the introspection model on recorded forest flights
(:mod:`datagen.forest_frames` files).

Protocol: the training file's forests are split (by forest, seeded) into the network's
training forests and calibration forests (``cal_frac``); the network learns on the first,
each label's linear SVM on the network's features of the first, and its Platt sigmoid and
alarm threshold (best F1) on the calibration forests. The held-out file's forests are used
once, for :func:`evaluate`: precision, recall, ROC-AUC and PR-AUC per label, overall and per
condition, and the lead time of the alarm at failure onsets (:func:`lead_times`).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from datagen import forest_layout as FL
from datagen.errors import DatasetError
from datagen.layout import SAMPLES
from learn.forest.introspection import (
    Frames,
    IntrospectionConfig,
    Introspector,
    LinearScore,
    TrainConfig,
    embed,
    lead_times,
    temporal_input,
    train_net,
)
from learn.forest.smoothing import SmoothedScore
from learn.metrics import binary_metrics

log = logging.getLogger(__name__)


def read_frames(paths: Sequence[str | Path], rows: slice | None = None) -> Frames:
    """Every recorded frame of the files ``paths`` as one :class:`Frames` (flights in row
    order, frames in time order; a flight's segments are segments here)."""
    imgs, labs, segs, conds, groups = [], [], [], [], []
    seg_base = 0
    for p in paths:
        try:
            with h5py.File(p, "r") as f:
                g = f[SAMPLES]
                sl = rows or slice(None)
                im = g[FL.IMAGES][sl]
                lab = g[FL.LABELS_COL][sl].astype(np.float32)
                seg = g[FL.SEGMENT][sl].astype(np.int64)
                fam = [s.decode() if isinstance(s, bytes) else str(s) for s in g[FL.FAMILY][sl]]
                seed = g[FL.SEED][sl]
        except (OSError, KeyError) as e:
            raise DatasetError(f"{p} is not a forest frames dataset ({e}); generate one with "
                               "`f2f generate --scene forest --preset introspection`") from e
        n, F = im.shape[:2]
        imgs.append(im.reshape(n * F, *im.shape[2:]))
        labs.append(lab.reshape(n * F, -1))
        s = seg + seg_base + (np.arange(n) * 10_000)[:, None]
        segs.append(s.reshape(-1))
        seg_base += n * 10_000
        conds.append(np.repeat(np.asarray(fam, object), F))
        groups.append(np.repeat(seed, F))
    seg_all = np.concatenate(segs)
    return Frames(np.concatenate(imgs), Frames.prev_from_segments(seg_all),
                  np.concatenate(labs), np.concatenate(conds), np.concatenate(groups))


def split_forests(frames: Frames, cal_frac: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Row indices (sorted) of the training and calibration forests."""
    forests = np.unique(frames.group)
    rng = np.random.default_rng(seed)
    n_cal = max(1, int(round(cal_frac * len(forests)))) if len(forests) > 1 else 0
    cal = set(rng.permutation(forests)[:n_cal].tolist())
    is_cal = np.array([g in cal for g in frames.group])
    return np.flatnonzero(~is_cal), np.flatnonzero(is_cal)


def fit_introspector(
    frames: Frames, cfg: IntrospectionConfig, tc: TrainConfig, trigger: str,
    cal_frac: float = 0.2, C: float = 0.01, progress: bool = True,
) -> tuple[Introspector, dict[str, Any]]:
    """Train the network (``progress``: its progress bar), then one :class:`LinearScore`
    per label (module doc)."""
    tr, cal = split_forests(frames, cal_frac, tc.seed)
    ftr, fcal = frames.subset(tr), frames.subset(cal)
    net, hist = train_net(ftr, cfg, tc, progress=progress)
    x_tr, _ = embed(net, ftr)
    x_cal, _ = embed(net, fcal)
    scores = {}
    for j, name in enumerate(cfg.labels):
        k_tr = ~np.isnan(ftr.labels[:, j])
        k_cal = ~np.isnan(fcal.labels[:, j])
        scores[name] = LinearScore.fit(x_tr[k_tr], ftr.labels[k_tr, j], x_cal[k_cal],
                                       fcal.labels[k_cal, j], C=C, seed=tc.seed)
    info = {"train_frames": len(tr), "calibration_frames": len(cal),
            "train_forests": int(len(np.unique(ftr.group))),
            "calibration_forests": int(len(np.unique(fcal.group))),
            "loss": hist.loss, "train_seconds": hist.seconds,
            "thresholds": {k: s.threshold for k, s in scores.items()}}
    # the saved model holds no wall time: the same frames and seeds give the same file bytes,
    # so the failure jobs keyed by its SHA-256 keep their names when it is trained again
    meta = {k: v for k, v in info.items() if k != "train_seconds"}
    return Introspector(net, scores, trigger, meta), info


def evaluate(intro: Introspector, frames: Frames, min_run: int = 3) -> dict[str, Any]:
    """Per-label metrics on ``frames`` (held-out forests): overall, per condition, lead time
    (frames and seconds at 16 fps) at failure onsets."""
    flows = temporal_input(frames, intro.cfg)
    feats, _ = embed(intro.net, frames, flows)
    out: dict[str, Any] = {}
    for j, name in enumerate(intro.cfg.labels):
        sc = intro.scores[name]
        out[name] = score_metrics(sc(feats), frames.labels[:, j], frames, sc.threshold, min_run)
    return out


def score_metrics(s: np.ndarray, y: np.ndarray, frames: Frames, threshold: float,
                  min_run: int = 3) -> dict[str, Any]:
    """Metrics of failure score ``s`` (N,) against label ``y`` (N,) (NaN: unknown) on
    ``frames``: overall, per condition, and the alarm's lead time at failure onsets."""
    from learn.forest.stats import bootstrap_auc

    known = ~np.isnan(y)
    res: dict[str, Any] = {"overall": binary_metrics(y[known], s[known], threshold)}
    # forests are the independent units: the AUC's interval resamples whole forests
    res["roc_auc_ci"] = bootstrap_auc(y[known], s[known], np.random.default_rng(0),
                                      frames.group[known]).as_dict()
    per: dict[str, Any] = {}
    for c in sorted(set(frames.condition.tolist())):
        m = known & (frames.condition == c)
        per[c] = binary_metrics(y[m], s[m], threshold)
        per[c]["failure_rate"] = float(y[m].mean()) if m.any() else float("nan")
    res["per_condition"] = per
    res["failure_rate"] = float(y[known].mean()) if known.any() else float("nan")
    res["known_frames"] = int(known.sum())
    on = lead_times(s, np.nan_to_num(y), frames.prev, threshold, min_run=min_run)
    det = on.lead[on.detected]
    res["lead"] = {
        "onsets": int(len(on.lead)), "detected": int(on.detected.sum()),
        "before_onset": int((on.lead > 0).sum()),
        "median_frames": float(np.median(det)) if len(det) else float("nan"),
        "median_s": float(np.median(det)) / 16.0 if len(det) else float("nan"),
        "leads": on.lead.tolist(),
    }
    return res


def evaluate_label(intro: Introspector, test: Frames, y_test: np.ndarray,
                   train: Frames | None = None, y_train: np.ndarray | None = None,
                   cal_frac: float = 0.2, C: float = 0.01, seed: int = 0,
                   min_run: int = 3, windows: Sequence[int] = (),
                   smoothed: SmoothedScore | None = None) -> dict[str, Any]:
    """A label the network was not trained on (e.g. the trajectory label), on held-out
    ``test`` frames: ``"trigger"``, the model's own failure score (its trigger label's
    SVM); with training frames and their labels also ``"svm"``, a linear SVM on the
    network's fc7 features fitted to this label the way :func:`fit_introspector` fits its
    labels (SVM on the training forests, Platt and threshold on calibration forests split
    off them); with ``windows`` also ``"smoothed"``, the same SVM's decision averaged
    causally over the window of ``windows`` that scores best on the calibration forests
    (:class:`learn.forest.smoothing.SmoothedScore`; ``smoothed`` reuses one fitted
    before, its ``"score"`` entry)."""
    feats, _ = embed(intro.net, test)
    trig = intro.scores[intro.trigger]
    out: dict[str, Any] = {"trigger": score_metrics(trig(feats), y_test, test, trig.threshold,
                                                    min_run)}
    if train is not None and y_train is not None:
        tr, cal = split_forests(train, cal_frac, seed)
        x, _ = embed(intro.net, train)
        k_tr = tr[~np.isnan(y_train[tr])]
        k_cal = cal[~np.isnan(y_train[cal])]
        if len(np.unique(y_train[k_tr])) < 2 or len(np.unique(y_train[k_cal])) < 2:
            out["svm"] = {"skipped": "the label has one class on the training or calibration "
                          "forests"}
        else:
            sc = LinearScore.fit(x[k_tr], y_train[k_tr], x[k_cal], y_train[k_cal], C=C,
                                 seed=seed)
            out["svm"] = score_metrics(sc(feats), y_test, test, sc.threshold, min_run)
            out["svm"]["train_frames"] = int(len(k_tr))
            out["svm"]["calibration_frames"] = int(len(k_cal))
            out["svm"]["score"] = sc.to_dict()  # the fitted score (a flight's trigger)
            if windows or smoothed is not None:
                if smoothed is None:
                    # the window is chosen on the calibration forests' own time order
                    fcal = train.subset(k_cal)
                    smoothed = SmoothedScore.calibrate(sc, x[k_cal], y_train[k_cal],
                                                       fcal.prev, windows)
                out["smoothed"] = score_metrics(smoothed(feats, test.prev), y_test, test,
                                                smoothed.threshold, min_run)
                out["smoothed"].update({
                    "window": smoothed.window, "selection": smoothed.selection,
                    "train_frames": int(len(k_tr)), "calibration_frames": int(len(k_cal)),
                    "score": smoothed.to_dict()})
    return out
