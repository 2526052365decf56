"""The purely reactive controller of the paper's Fig. 8 (its [23]): camera image in,
heading command out, learned by imitation (:mod:`learn.forest.dagger`) of an expert that
flies the deliberative planner on rendered true depth.

The command is the end-heading change of the primitive to fly (the planner's 78 arcs span
-90..+90 deg), predicted as one of ``bins`` classes (a tree ahead makes left and right both
right answers: a classifier keeps the two modes apart where a regression would average them
into the trunk). Input: the same two streams as the introspection network (RGB thumbnail and
optical-flow stack, :mod:`learn.forest.introspection`), so the controller sees motion too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from f2f.errors import InvalidParameterError
from learn.forest.introspection import (
    Frames,
    IntrospectionConfig,
    _Stream,
    spatial_input,
    temporal_input,
)


@dataclass(frozen=True)
class ReactiveConfig:
    bins: int = 15  # heading-change classes over [-max_turn, +max_turn]
    max_turn: float = math.pi / 2  # [rad], the primitive library's extreme end heading
    net: IntrospectionConfig = field(default_factory=lambda: IntrospectionConfig(labels=()))
    epochs: int = 6
    batch: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 1


def bin_centers(cfg: ReactiveConfig) -> np.ndarray:
    """(bins,) heading changes [rad] the classes stand for."""
    return np.linspace(-cfg.max_turn, cfg.max_turn, cfg.bins)


def to_bin(turn: np.ndarray, cfg: ReactiveConfig) -> np.ndarray:
    """Nearest class of each heading change [rad]."""
    c = bin_centers(cfg)
    return np.argmin(np.abs(np.asarray(turn, float)[:, None] - c[None]), axis=1)


class ReactiveNet(nn.Module):
    def __init__(self, cfg: ReactiveConfig) -> None:
        super().__init__()
        n = cfg.net
        self.config = cfg
        self.spatial = _Stream(3, n.channels, 2, n.fc6, n.feat, n.dropout)
        tw = tuple(max(8, c // 2) for c in n.channels)
        self.temporal = _Stream(2 * n.flow_frames, tw, 1, n.fc6 // 2, n.feat, n.dropout)
        self.head = nn.Linear(2 * n.feat, cfg.bins)

    def forward(self, rgb: torch.Tensor, flo: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.spatial(rgb), self.temporal(flo)], dim=1))


def fit_reactive(frames: Frames, turn: np.ndarray, cfg: ReactiveConfig) -> ReactiveNet:
    """Train on frames (their ``labels`` are ignored) with the expert's heading change
    ``turn`` (N,) [rad] per frame; cross-entropy, AdamW, one-cycle learning rate."""
    if len(turn) != len(frames.images) or len(turn) < 2:
        raise InvalidParameterError(
            f"reactive training needs one expert command per frame (>= 2): "
            f"{len(frames.images)} frames, {len(turn)} commands")
    torch.manual_seed(cfg.seed)
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        rgb = torch.from_numpy(spatial_input(frames.images))
        flo = torch.from_numpy(temporal_input(frames, cfg.net))
        y = torch.from_numpy(to_bin(turn, cfg))
        net = ReactiveNet(cfg)
        opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        steps = max(1, cfg.epochs * math.ceil(len(y) / cfg.batch))
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, cfg.lr, total_steps=steps)
        gen = torch.Generator().manual_seed(cfg.seed)
        # Soft targets: neighbouring bins are nearly as good a heading as the expert's.
        c = torch.from_numpy(bin_centers(cfg)).float()
        width = float(c[1] - c[0]) if cfg.bins > 1 else 1.0
        soft = torch.softmax(-((c[None] - c[y][:, None]) / width) ** 2, dim=1)
        for _ in range(cfg.epochs):
            net.train()
            perm = torch.randperm(len(y), generator=gen)
            for s in range(0, len(perm), cfg.batch):
                b = perm[s : s + cfg.batch]
                if len(b) < 2:
                    continue
                logp = torch.log_softmax(net(rgb[b], flo[b]), dim=1)
                loss = -(soft[b] * logp).sum(1).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                sched.step()
    finally:
        torch.set_num_threads(threads)
    return net.eval()


@torch.inference_mode()
def predict_turn(net: ReactiveNet, rgb: np.ndarray, flo: np.ndarray) -> np.ndarray:
    """(N,) heading change [rad] of the most probable class, from network inputs
    (:func:`~learn.forest.introspection.spatial_input` / ``temporal_input``)."""
    logits = net(torch.from_numpy(rgb), torch.from_numpy(flo))
    return np.asarray(bin_centers(net.config)[logits.argmax(1).numpy()], float)
