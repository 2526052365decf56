"""Deep introspection: predict perception failure from the camera stream (the paper's [2]).

The paper's introspection is a spatio-temporal ConvNet, AlexNet-like, whose fc7 features
feed a linear SVM giving a failure score in [0, 1]; the same fc7 vectors are the features of
the failure-response classifiers and of the redundancy removal. Here, trained from scratch
on f2f forest frames (no downloaded weights), sized for a CPU:

* **spatial stream**: the current frame, an RGB thumbnail (default 60 x 80);
* **temporal stream**: the dense optical flow (OpenCV Farneback) of the last
  ``flow_frames`` frame pairs at half the thumbnail's resolution: what motion the camera
  sees (fast yaw, blur, frozen frames, and the parallax depth from motion needs);
* each stream: conv blocks (conv, BatchNorm, ReLU, max-pool) -> fc6 -> fc7 (ReLU); the
  two fc7 vectors concatenated are the *features* (``2 * feat`` wide; the first ``feat``
  are the spatial stream's fc7, the paper's response features);
* a multi-label head on the features predicts every perception-failure label given
  (the depth-quality label and the trajectory-labelling label), trained with BCE.

The *failure score* of a label is a linear SVM on the (frozen) features, Platt-scaled to
[0, 1] on frames the network was not trained on (:class:`LinearScore`); an alarm is a score
at or above its threshold. :class:`Introspector` is the online form: push each camera frame,
read the scores.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np
import torch
from sklearn.linear_model import LogisticRegression
from sklearn.svm import LinearSVC
from torch import nn

from f2f.errors import InvalidParameterError
from f2f.shipped import ShippedFile
from learn.errors import CheckpointError
from sim.config import from_dict

log = logging.getLogger(__name__)

FORMAT = "f2f-introspection-1"


@dataclass(frozen=True)
class IntrospectionConfig:
    height: int = 60  # thumbnail rows [px] (the 240 x 320 camera / 4)
    width: int = 80  # thumbnail columns [px]
    flow_frames: int = 2  # optical-flow fields in the temporal stream
    channels: tuple[int, int, int, int] = (24, 48, 96, 96)  # spatial conv widths
    fc6: int = 256
    feat: int = 128  # fc7 width per stream
    dropout: float = 0.5
    labels: tuple[str, ...] = ("depth", "trajectory")  # failure labels the head predicts


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 8
    batch: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 1  # torch intra-op threads (the machine is shared)
    flip: bool = True  # mirror half of each batch left-right (flow u negated): failure
    # labels do not depend on the side a scene is seen from


# -- inputs ------------------------------------------------------------------------------
def thumbnail(image: np.ndarray, cfg: IntrospectionConfig) -> np.ndarray:
    """An RGB frame (H, W, 3) uint8 -> the network's thumbnail (h, w, 3) uint8."""
    if image.shape[:2] == (cfg.height, cfg.width):
        return np.ascontiguousarray(image)
    return cv2.resize(image, (cfg.width, cfg.height), interpolation=cv2.INTER_AREA)


def flow(prev: np.ndarray, cur: np.ndarray) -> np.ndarray:
    """Farneback optical flow (2, h/2, w/2) float32 [px at half resolution] of two RGB
    thumbnails, clipped to +-8 px."""
    g0 = cv2.cvtColor(prev, cv2.COLOR_RGB2GRAY)
    g1 = cv2.cvtColor(cur, cv2.COLOR_RGB2GRAY)
    h, w = g0.shape
    g0 = cv2.resize(g0, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    g1 = cv2.resize(g1, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    f = cv2.calcOpticalFlowFarneback(g0, g1, None, 0.5, 2, 7, 3, 5, 1.1, 0)
    return np.clip(np.moveaxis(f, 2, 0), -8.0, 8.0).astype(np.float32)


class Frames(NamedTuple):
    """Consecutive thumbnails of flights, with failure labels.

    ``prev[i]`` is the row of the frame before row i in the same flight segment, or i itself
    at a segment's start (after a take-off, a reset or a maneuver: no motion history).
    """

    images: np.ndarray  # (N, h, w, 3) uint8 thumbnails
    prev: np.ndarray  # (N,) int64
    labels: np.ndarray  # (N, L) float32 1 failed / 0 ok / NaN unknown
    condition: np.ndarray  # (N,) str
    group: np.ndarray  # (N,) int forest seed

    @staticmethod
    def prev_from_segments(segment: np.ndarray) -> np.ndarray:
        """``prev`` for rows in time order whose segment ids (N,) mark contiguous runs."""
        seg = np.asarray(segment)
        prev = np.arange(len(seg)) - 1
        start = np.ones(len(seg), bool)
        start[1:] = seg[1:] != seg[:-1]
        prev[start] = np.flatnonzero(start)
        return prev

    def subset(self, rows: np.ndarray) -> Frames:
        """Rows ``rows`` (sorted) with ``prev`` re-pointed; a predecessor left out makes the
        row a segment start."""
        rows = np.asarray(rows, np.int64)
        pos = -np.ones(len(self.images), np.int64)
        pos[rows] = np.arange(len(rows))
        p = pos[self.prev[rows]]
        p[p < 0] = np.arange(len(rows))[p < 0]
        return Frames(self.images[rows], p, self.labels[rows], self.condition[rows],
                      self.group[rows])


def temporal_input(frames: Frames, cfg: IntrospectionConfig,
                   cache: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """(N, 2 * flow_frames, h/2, w/2) float32 flow stacks, newest first, scaled by 1/4."""
    h, w = cfg.height // 2, cfg.width // 2
    own: dict[int, np.ndarray] = {} if cache is None else cache

    def f_of(i: int) -> np.ndarray:
        j = int(frames.prev[i])
        if j == i:
            return np.zeros((2, h, w), np.float32)
        if i not in own:
            own[i] = flow(frames.images[j], frames.images[i])
        return own[i]

    out = np.zeros((len(frames.images), 2 * cfg.flow_frames, h, w), np.float32)
    for i in range(len(frames.images)):
        k = i
        for s in range(cfg.flow_frames):
            out[i, 2 * s : 2 * s + 2] = f_of(k)
            k = int(frames.prev[k])
    return out / 4.0


def spatial_input(images: np.ndarray) -> np.ndarray:
    """(N, 3, h, w) float32 in [0, 1] from (N, h, w, 3) uint8."""
    return np.ascontiguousarray(np.moveaxis(images, 3, 1), np.float32) / 255.0


class MotionStream:
    """The online form of the network's inputs: push camera frames one at a time, get the
    newest frame's (spatial, temporal) inputs, the flow stack built as
    :func:`temporal_input` builds it for consecutive frames of one segment. ``reset()``
    at a segment's start (no motion history). Shared by :class:`Introspector` and the
    reactive controller online (:class:`learn.forest.systems.OnlineReactive`)."""

    def __init__(self, cfg: IntrospectionConfig) -> None:
        self.cfg = cfg
        self.last: np.ndarray | None = None  # the previous thumbnail of this segment
        self.flows: deque[np.ndarray] = deque(maxlen=cfg.flow_frames)  # newest first

    def reset(self) -> None:
        self.last = None
        self.flows.clear()

    def push(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rgb (1, 3, h, w), flow (1, 2 * flow_frames, h/2, w/2)) float32 of the newest
        frame (RGB, any size); missing history is zero flow."""
        cfg = self.cfg
        th = thumbnail(image, cfg)
        h, w = cfg.height // 2, cfg.width // 2
        if self.last is not None:
            self.flows.appendleft(flow(self.last, th))
        self.last = th
        stack = list(self.flows) + [np.zeros((2, h, w), np.float32)] * cfg.flow_frames
        flo = (np.concatenate(stack[: cfg.flow_frames])[None] / 4.0).astype(np.float32)
        return spatial_input(th[None]), flo


# -- the network ---------------------------------------------------------------------------
def _block(cin: int, cout: int, k: int = 3, stride: int = 1, pool: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = [nn.Conv2d(cin, cout, k, stride, k // 2, bias=False),
                               nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]
    if pool:
        layers.append(nn.MaxPool2d(2))
    return nn.Sequential(*layers)


class _Stream(nn.Module):
    def __init__(self, cin: int, widths: Sequence[int], stride1: int, fc6: int, feat: int,
                 dropout: float) -> None:
        super().__init__()
        c1, c2, c3, c4 = widths
        self.conv = nn.Sequential(
            _block(cin, c1, 5, stride1), _block(c1, c2), _block(c2, c3, pool=False),
            _block(c3, c4), nn.AdaptiveAvgPool2d((3, 4)))
        self.fc6 = nn.Sequential(nn.Flatten(), nn.Linear(c4 * 12, fc6), nn.ReLU(inplace=True),
                                 nn.Dropout(dropout))
        self.fc7 = nn.Sequential(nn.Linear(fc6, feat), nn.ReLU(inplace=True))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc7(self.fc6(self.conv(x)))


class IntrospectionNet(nn.Module):
    """Two-stream ConvNet (module doc). ``forward`` returns (logits (B, L), features (B, 2f))."""

    def __init__(self, cfg: IntrospectionConfig) -> None:
        super().__init__()
        self.config = cfg
        self.spatial = _Stream(3, cfg.channels, 2, cfg.fc6, cfg.feat, cfg.dropout)
        tw = tuple(max(8, c // 2) for c in cfg.channels)
        self.temporal = _Stream(2 * cfg.flow_frames, tw, 1, cfg.fc6 // 2, cfg.feat, cfg.dropout)
        self.drop = nn.Dropout(cfg.dropout)
        self.head = nn.Linear(2 * cfg.feat, len(cfg.labels))

    def forward(self, rgb: torch.Tensor, flo: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f = torch.cat([self.spatial(rgb), self.temporal(flo)], dim=1)
        return self.head(self.drop(f)), f


# -- training ----------------------------------------------------------------------------
class History(NamedTuple):
    loss: list[float]  # mean training loss per epoch
    seconds: float


def train_net(frames: Frames, cfg: IntrospectionConfig, tc: TrainConfig,
              flows: np.ndarray | None = None, progress: bool = True
              ) -> tuple[IntrospectionNet, History]:
    """Train an :class:`IntrospectionNet` on ``frames`` (BCE per label, labels weighted
    to balance their classes, NaN labels masked); returns it in eval mode. ``progress``: a
    progress bar over the batches of every epoch (the epoch and the last epoch's loss in
    it), as ``learn.train`` shows."""
    import time

    from tqdm import tqdm

    if frames.labels.shape[1] != len(cfg.labels):
        raise InvalidParameterError(
            f"frames carry {frames.labels.shape[1]} labels, the config names {cfg.labels}")
    torch.manual_seed(tc.seed)
    threads = torch.get_num_threads()
    torch.set_num_threads(tc.threads)
    t0 = time.perf_counter()
    bar = tqdm(total=tc.epochs * math.ceil(len(frames.images) / tc.batch), unit="batch",
               desc="introspection flow input", leave=False, disable=not progress)
    try:
        flo = torch.from_numpy(temporal_input(frames, cfg) if flows is None else flows)
        bar.reset()  # the batches' rate and time left from here
        y = torch.from_numpy(np.nan_to_num(frames.labels, nan=0.0).astype(np.float32))
        known = torch.from_numpy(~np.isnan(frames.labels))
        pos = (y * known).sum(0)
        neg = known.sum(0) - pos
        pos_weight = (neg / pos.clamp(min=1.0)).clamp(0.1, 10.0)
        net = IntrospectionNet(cfg)
        opt = torch.optim.AdamW(net.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
        steps = tc.epochs * math.ceil(len(y) / tc.batch)
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, tc.lr, total_steps=max(steps, 1))
        gen = torch.Generator().manual_seed(tc.seed)
        bce = nn.BCEWithLogitsLoss(pos_weight=pos_weight, reduction="none")
        losses: list[float] = []
        for epoch in range(tc.epochs):
            bar.set_description(f"introspection epoch {epoch + 1}/{tc.epochs}")
            net.train()
            perm = torch.randperm(len(y), generator=gen)
            total, count = 0.0, 0
            for s in range(0, len(perm), tc.batch):
                b = perm[s : s + tc.batch]
                bar.update(1)
                if len(b) < 2:
                    continue
                rgb = torch.from_numpy(spatial_input(frames.images[b.numpy()]))
                fb = flo[b]
                if tc.flip:
                    rgb, fb = _mirror_half(rgb, fb, gen)
                logits, _ = net(rgb, fb)
                m = known[b].float()
                loss = (bce(logits, y[b]) * m).sum() / m.sum().clamp(min=1.0)
                opt.zero_grad()
                loss.backward()
                opt.step()
                sched.step()
                total += float(loss.detach()) * len(b)
                count += len(b)
            losses.append(total / max(count, 1))
            bar.set_postfix(loss=f"{losses[-1]:.4f}")
    finally:
        bar.close()
        torch.set_num_threads(threads)
    net.eval()
    return net, History(losses, time.perf_counter() - t0)


def _mirror_half(rgb: torch.Tensor, flo: torch.Tensor,
                 gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Mirror a random half of the batch left-right; the flow's u components change sign."""
    m = torch.rand(len(rgb), generator=gen) < 0.5
    if not m.any():
        return rgb, flo
    rgb, flo = rgb.clone(), flo.clone()
    rgb[m] = rgb[m].flip(-1)
    f = flo[m].flip(-1)
    f[:, 0::2] = -f[:, 0::2]
    flo[m] = f
    return rgb, flo


@torch.inference_mode()
def embed(net: IntrospectionNet, frames: Frames, flows: np.ndarray | None = None,
          batch: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """(features (N, 2f) float32, head probabilities (N, L)) of every frame."""
    net.eval()
    cfg = net.config
    flo_all = temporal_input(frames, cfg) if flows is None else flows
    feats, probs = [], []
    for s in range(0, len(frames.images), batch):
        rgb = torch.from_numpy(spatial_input(frames.images[s : s + batch]))
        logits, f = net(rgb, torch.from_numpy(flo_all[s : s + batch]))
        feats.append(f.numpy())
        probs.append(torch.sigmoid(logits).numpy())
    d = 2 * cfg.feat
    return (np.concatenate(feats) if feats else np.zeros((0, d), np.float32),
            np.concatenate(probs) if probs else np.zeros((0, len(cfg.labels)), np.float32))


@dataclass
class LinearScore:
    """A linear SVM on the features, its decision value Platt-scaled to a failure score
    ``sigmoid(a * (w . x + b) + c)`` in [0, 1]; ``threshold`` is the alarm level."""

    w: np.ndarray  # (d,) float64
    b: float
    a: float
    c: float
    threshold: float = 0.5

    def __call__(self, features: np.ndarray) -> np.ndarray:
        z = self.a * (np.asarray(features, np.float64) @ self.w + self.b) + self.c
        return 1.0 / (1.0 + np.exp(-np.clip(z, -50, 50)))

    @staticmethod
    def fit(x_svm: np.ndarray, y_svm: np.ndarray, x_cal: np.ndarray, y_cal: np.ndarray,
            C: float = 0.01, seed: int = 0) -> LinearScore:
        """SVM on (x_svm, y_svm); Platt's sigmoid on its decisions over (x_cal, y_cal), frames
        the SVM did not see. The threshold maximizes F1 on the calibration frames."""
        from learn.metrics import best_f1_threshold

        for name, y in (("SVM", y_svm), ("calibration", y_cal)):
            if len(np.unique(y)) < 2:
                raise InvalidParameterError(
                    f"the {name} frames hold one class only; fly more (or degraded) forests")
        mu, sd = x_svm.mean(0), x_svm.std(0) + 1e-6
        svm = LinearSVC(C=C, class_weight="balanced", max_iter=20000, random_state=seed)
        svm.fit((x_svm - mu) / sd, y_svm.astype(int))
        w = svm.coef_[0] / sd
        b = float(svm.intercept_[0] - (svm.coef_[0] * mu / sd).sum())
        dec = (x_cal @ w + b)[:, None]
        platt = LogisticRegression(C=1e4, max_iter=1000).fit(dec, y_cal.astype(int))
        sc = LinearScore(w, b, float(platt.coef_[0, 0]), float(platt.intercept_[0]))
        sc.threshold = float(best_f1_threshold(y_cal, sc(x_cal)))
        return sc

    def to_dict(self) -> dict[str, Any]:
        return {"w": self.w.tolist(), "b": self.b, "a": self.a, "c": self.c,
                "threshold": self.threshold}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> LinearScore:
        return LinearScore(np.asarray(d["w"], np.float64), float(d["b"]), float(d["a"]),
                           float(d["c"]), float(d["threshold"]))


# -- the online form and its file ------------------------------------------------------------
class Introspector:
    """A trained network and one :class:`LinearScore` per label, used frame by frame:
    ``push(image)`` returns the scores; ``reset()`` at a segment's start (no motion)."""

    def __init__(self, net: IntrospectionNet, scores: dict[str, LinearScore],
                 trigger: str, meta: dict[str, Any] | None = None) -> None:
        if trigger not in scores:
            raise InvalidParameterError(f"trigger label {trigger!r} has no score; "
                                        f"use one of {sorted(scores)}")
        self.net, self.scores, self.trigger = net.eval(), scores, trigger
        self.meta = meta or {}
        self.cfg = net.config
        self.stream = MotionStream(self.cfg)
        self.last_features = np.zeros(2 * self.cfg.feat, np.float32)

    def reset(self) -> None:
        self.stream.reset()

    @torch.inference_mode()
    def push(self, image: np.ndarray) -> dict[str, float]:
        """Scores {label: failure score} for the newest frame (RGB, any size)."""
        rgb, flo = self.stream.push(image)
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            _, f = self.net(torch.from_numpy(rgb), torch.from_numpy(flo))
        finally:
            torch.set_num_threads(threads)
        self.last_features = f.numpy()[0]
        return {k: float(s(self.last_features[None])[0]) for k, s in self.scores.items()}

    def alarm(self, scores: dict[str, float]) -> bool:
        return scores[self.trigger] >= self.scores[self.trigger].threshold

    def save(self, path: str | os.PathLike[str]) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "format": FORMAT,
            "config": json.dumps(dataclasses.asdict(self.cfg)),
            "scores": json.dumps({k: s.to_dict() for k, s in self.scores.items()}),
            "trigger": self.trigger,
            "meta": json.dumps(self.meta, default=str),
            "state_dict": {k: v.detach().cpu() for k, v in self.net.state_dict().items()},
        }
        tmp = p.with_name(p.name + ".tmp")
        torch.save(payload, tmp)
        os.replace(tmp, p)
        return p

    @staticmethod
    def load(path: str | os.PathLike[str]) -> Introspector:
        p = Path(path)
        fix = "train one with `f2f train --model introspection` (see docs/forest.md)"
        if not p.is_file():
            raise CheckpointError(f"no introspection model at {str(p)!r}; {fix}")
        try:
            payload = torch.load(p, map_location="cpu", weights_only=True)
            if payload.get("format") != FORMAT:
                raise CheckpointError(f"{str(p)!r} is not an f2f introspection model; {fix}")
            cfg = from_dict(IntrospectionConfig, json.loads(payload["config"]))
            net = IntrospectionNet(cfg)
            net.load_state_dict(payload["state_dict"], strict=True)
            scores = {k: LinearScore.from_dict(v)
                      for k, v in json.loads(payload["scores"]).items()}
            return Introspector(net, scores, str(payload["trigger"]),
                                json.loads(payload["meta"]))
        except CheckpointError:
            raise
        except Exception as e:  # noqa: BLE001 - any unreadable payload is the same user error
            raise CheckpointError(f"introspection model {str(p)!r} is corrupt or does not fit "
                                  f"this code ({type(e).__name__}: {e}); {fix}") from e


# -- evaluation ------------------------------------------------------------------------------
class Onsets(NamedTuple):
    lead: np.ndarray  # (k,) frames the alarm run began before each failure onset (< 0: late)
    detected: np.ndarray  # (k,) bool, an alarm within ``late`` frames after the onset


def lead_times(score: np.ndarray, label: np.ndarray, prev: np.ndarray, threshold: float,
               min_run: int = 3, late: int = 16) -> Onsets:
    """Lead time of the alarm at every failure onset in time-ordered rows.

    An *onset* is a frame whose label is 1 after an ok frame (or a segment start), starting
    a run of at least ``min_run`` failed frames (the trigger's length), with the previous
    frame known ok. Its lead time is the number of frames from the start of the alarm run
    (consecutive frames with ``score >= threshold``) that is on at the onset to the onset
    (0: the alarm rises on the onset's frame); when the alarm is off at the onset, the
    first alarm within ``late`` frames gives a negative lead; none: not detected.
    """
    s = np.asarray(score) >= threshold
    y = np.asarray(label) > 0.5
    n = len(y)
    start = np.asarray(prev) == np.arange(n)
    leads, det = [], []
    for t in range(1, n):
        if start[t] or not y[t] or y[t - 1]:
            continue
        run_end = t
        while run_end + 1 < n and not start[run_end + 1] and y[run_end + 1]:
            run_end += 1
        if run_end - t + 1 < min_run:
            continue
        if s[t]:
            k = t
            while k - 1 >= 0 and not start[k] and s[k - 1]:
                k -= 1
            leads.append(t - k)
            det.append(True)
            continue
        j = t + 1
        while j < n and j <= t + late and not start[j] and not s[j]:
            j += 1
        hit = j < n and j <= t + late and not start[j] and s[j]
        leads.append(-(j - t) if hit else -late - 1)
        det.append(bool(hit))
    return Onsets(np.asarray(leads, np.int64), np.asarray(det, bool))


class IntrospectionDetector:
    """:class:`Introspector` as the failure collector's detector
    (``datagen.forest_failures.Detector``): one score (the trigger label's), the full
    features online, and the spatial stream's fc7 as the response features."""

    def __init__(self, intro: Introspector) -> None:
        self.intro = intro
        self.feature_dim = 2 * intro.cfg.feat
        self.response_dim = intro.cfg.feat

    def reset(self) -> None:
        self.intro.reset()

    def push(self, image: np.ndarray) -> float:
        return self.intro.push(image)[self.intro.trigger]

    def alarm(self, score: float) -> bool:
        return score >= self.intro.scores[self.intro.trigger].threshold

    @property
    def last_features(self) -> np.ndarray:
        return self.intro.last_features

    @torch.inference_mode()
    def response_features(self, thumbnails: np.ndarray) -> np.ndarray:
        th = np.stack([thumbnail(t, self.intro.cfg) for t in thumbnails])
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            f = self.intro.net.spatial(torch.from_numpy(spatial_input(th)))
        finally:
            torch.set_num_threads(threads)
        return np.asarray(f.numpy(), np.float32)


class LabelDetector(IntrospectionDetector):
    """An :class:`IntrospectionDetector` whose alarm is another per-frame score on the same
    network's features: ``score`` (a :class:`LinearScore` on the full fc7 features, e.g. the
    SVM fitted to the trajectory label by :func:`learn.forest.introspection_fit.evaluate_label`)
    and its ``threshold``, in place of the model's own trigger label. The network, its
    motion stream and the response features are the model's."""

    def __init__(self, intro: Introspector, score: LinearScore, label: str) -> None:
        super().__init__(intro)
        if len(score.w) != self.feature_dim:
            raise InvalidParameterError(
                f"the {label!r} score has {len(score.w)} weights but the introspection model's "
                f"features have {self.feature_dim}; fit it on this model's features")
        self.score, self.label = score, label

    def push(self, image: np.ndarray) -> float:
        self.intro.push(image)  # the network's features of the newest frame
        return float(self.score(self.intro.last_features[None])[0])

    def alarm(self, score: float) -> bool:
        return score >= self.score.threshold


def load_detector(path: str) -> IntrospectionDetector:
    """The detector of a saved :class:`Introspector` (picklable as
    ``functools.partial(load_detector, path)``, for worker processes)."""
    return IntrospectionDetector(Introspector.load(path))


def load_shipped_detector(model: ShippedFile) -> IntrospectionDetector:
    """The detector of a saved :class:`Introspector` whose bytes travelled with the job
    (``functools.partial(load_shipped_detector, ShippedFile.of(path))``: worker processes
    and Ray nodes without the driver's file system)."""
    return load_detector(str(model.local_path()))
