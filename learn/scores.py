"""Scoring a dataset with a trained model: devices and threads, failure probabilities,
AEAD anomaly scores (used by training, :mod:`learn.evaluate` and :mod:`learn.predict`)."""

from __future__ import annotations

import math
import os
import re

import numpy as np
import torch
from torch.utils.data import DataLoader

from f2f.errors import InvalidParameterError
from learn import constants as C
from learn.models.aead import AEAD
from learn.models.base import FailurePredictor, inputs_from_batch
from sim.config import ConfigValueError

DEVICE = re.compile(r"auto|cpu|mps|cuda(:\d+)?")  # the names --device accepts
DEVICES = "auto, cpu, cuda, cuda:N or mps"


def check_device(name: str, owner: str = "") -> None:
    """Refuse a device name torch would not parse (before any work starts).

    Raises:
        ConfigValueError: naming ``device`` and the accepted names.
    """
    if not isinstance(name, str) or not DEVICE.fullmatch(name):
        raise ConfigValueError("device", name, DEVICES, owner=owner)


def resolve_device(name: str) -> torch.device:
    check_device(name)
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise InvalidParameterError(f"device {name!r} asked for but CUDA is not available; "
                                    "use --device cpu or auto")
    return torch.device(name)


def set_threads(n: int) -> None:
    torch.set_num_threads(n if n > 0 else (os.cpu_count() or 1))


def to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


@torch.no_grad()
def predict_scores(model: FailurePredictor, dl: DataLoader[dict[str, torch.Tensor]],
                   device: torch.device) -> tuple[np.ndarray, np.ndarray, float]:
    """(labels, failure probabilities, mean BCE loss) over a loader, model in eval mode."""
    model.eval()
    ys, ps, loss_sum, n = [], [], 0.0, 0
    for batch in dl:
        batch = to_device(batch, device)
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
        batch = to_device(batch, device)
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
