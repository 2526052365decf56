"""A user's failure predictor, scored on a case's samples.

Two kinds, chosen by ``--predictor SPEC``:

- ``module:callable`` (``module`` importable, e.g. from the working directory or an installed
  package): ``callable(batch) -> probabilities``. ``batch`` is a dict of numpy arrays, one row
  per sample, with the dataset columns a deployed predictor could see before the arm moves
  (:data:`INPUT_COLUMNS`, named and shaped as in docs/dataset.md: ``faulty_rgb`` (B,480,640,3)
  uint8, ``mask``, ``pick_px`` (B,2), ``waypoints`` (B,Wmax,7), ...). It returns B failure
  probabilities in [0, 1]. Labels, the clean image and the fault's identity are not in the
  batch.
- a path to an f2f checkpoint (a ``f2f train --out`` folder or its ``model.pt``): the
  samples go through exactly the input pipeline the model was trained with (they are
  written to a temporary f2f dataset file and read back with ``learn.dataset.F2FDataset``).
"""

from __future__ import annotations

import functools
import importlib
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from f2f.errors import InvalidNameError, InvalidParameterError

# Columns of a dataset row a predictor may use (what exists before the arm moves).
INPUT_COLUMNS = (
    "faulty_rgb", "mask", "waypoints", "waypoints_len", "waypoint_times", "gripper_commands",
    "ik_targets", "look_qpos", "camera_K", "camera_pose", "pick_xyz", "place_xyz", "pick_px",
    "place_px", "target_color", "detections", "seed",
)
BATCH_SIZE = 32


def batch_of(rows: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """The predictor's view of ``rows``: :data:`INPUT_COLUMNS` stacked along a first axis."""
    out: dict[str, np.ndarray] = {}
    for k in INPUT_COLUMNS:
        vals = [r[k] for r in rows]
        out[k] = np.array(vals, dtype=object) if isinstance(vals[0], str) else np.stack(vals)
    return out


def _check(p: Any, n: int, spec: str) -> np.ndarray:
    try:
        a = np.asarray(p, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"predictor {spec!r} returned {type(p).__name__}; it must "
                                    f"return {n} failure probabilities") from None
    if a.shape != (n,):
        raise InvalidParameterError(f"predictor {spec!r} returned {a.size} values for a batch "
                                    f"of {n}; return one failure probability per sample")
    if not np.all(np.isfinite(a)) or a.min() < 0.0 or a.max() > 1.0:
        raise InvalidParameterError(f"predictor {spec!r} returned values outside [0, 1]; "
                                    "return probabilities (e.g. torch.sigmoid of logits)")
    return a


class Predictor:
    """Scores lists of dataset rows; ``spec`` is what the results record."""

    def __init__(self, spec: str, fn: Callable[[list[dict[str, Any]], str], Any]) -> None:
        self.spec = spec
        self._fn = fn

    def __call__(self, rows: list[dict[str, Any]], config_json: str = "{}") -> np.ndarray:
        """Failure probabilities (B,) of ``rows``; ``config_json`` is the file attribute
        ``config`` of a dataset holding them (``{"panda": ...}``)."""
        return _check(self._fn(rows, config_json), len(rows), self.spec)


def _callable(spec: str) -> Predictor:
    mod_name, _, attr = spec.partition(":")
    if "" not in sys.path and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # `module:fn` from the working directory, as python -m
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as e:
        raise InvalidNameError(f"--predictor {spec!r}: cannot import module {mod_name!r} ({e}); "
                               "put it on PYTHONPATH or install its package") from None
    obj: Any = mod
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise InvalidNameError(f"--predictor {spec!r}: module {mod_name!r} has no "
                                   f"{attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise InvalidParameterError(f"--predictor {spec!r} is not callable")
    return Predictor(spec, lambda rows, _cfg: obj(batch_of(rows)))


def _checkpoint(path: Path, spec: str) -> Predictor:
    import h5py
    import torch
    from torch.utils.data import DataLoader

    from datagen.schema import ATTR_CONFIG, columns
    from datagen.writer import ShardWriter
    from learn.checkpoint import load_checkpoint
    from learn.dataset import F2FDataset, collate
    from learn.errors import CheckpointError
    from learn.evaluate import data_config_of
    from learn.models.base import FailurePredictor
    from learn.train import predict_scores

    ck = load_checkpoint(path)
    if not isinstance(ck.model, FailurePredictor):
        raise CheckpointError(f"--predictor {spec!r} holds a {ck.name!r} model, not a failure "
                              "predictor (AEAD flags faulty frames; it predicts no failure)")
    dcfg = data_config_of(ck.train_config)
    model: FailurePredictor = ck.model

    def score(rows: list[dict[str, Any]], config_json: str) -> np.ndarray:
        h, w = rows[0]["faulty_rgb"].shape[:2]
        wmax = rows[0]["waypoints"].shape[0]
        with tempfile.TemporaryDirectory(prefix="f2f-regress-") as tmp:
            f = Path(tmp) / "batch.h5"
            with ShardWriter(f, columns(h, w, wmax), "none", "regress") as wr:
                for r in rows:
                    wr.append(r)
            with h5py.File(f, "a") as fh:
                fh.attrs[ATTR_CONFIG] = config_json  # Waypoints2Img reads the table height
            ds = F2FDataset(f, dcfg)
            dl = DataLoader(ds, batch_size=BATCH_SIZE, collate_fn=collate)
            with torch.inference_mode():
                _, p, _ = predict_scores(model, dl, torch.device("cpu"))
            ds.close()
        return p

    return Predictor(spec, score)


@functools.lru_cache(maxsize=4)
def load(spec: str) -> Predictor:
    """The predictor ``spec`` names (see the module docstring); errors name the fix."""
    path = Path(spec)
    if path.exists():
        return _checkpoint(path, spec)
    if ":" in spec and all(spec.partition(":")[::2]):
        return _callable(spec)
    raise InvalidParameterError(f"--predictor {spec!r} is neither an existing checkpoint path "
                                "(an `f2f train --out` folder) nor module:callable")
