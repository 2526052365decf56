"""Checkpoints: ``DIR/model.pt`` holds the weights, the full config and the data's hash.

    save_checkpoint(run_dir, model, "mfp", train_config={...}, data_sha256=..., extra={...})
    ck = load_checkpoint(run_dir)      # ck.model (eval mode), ck.name, ck.train_config, ...

The payload is plain tensors and JSON strings, loaded with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
import zipfile
from pathlib import Path
from typing import Any, NamedTuple

import torch
from torch import nn

from f2f.errors import F2FError
from learn.errors import CheckpointError
from learn.models.registry import build_model, entry

CHECKPOINT_FILE = "model.pt"
FORMAT_VERSION = 1


class Checkpoint(NamedTuple):
    model: nn.Module  # rebuilt from its config, weights loaded, in eval mode
    name: str  # registry name
    model_config: dict[str, Any]
    train_config: dict[str, Any]
    data_sha256: str
    extra: dict[str, Any]  # e.g. split, selected epoch, validation metrics, AEAD threshold


def save_checkpoint(  # noqa: PLR0913
    run_dir: str | os.PathLike[str],
    model: nn.Module,
    name: str,
    train_config: dict[str, Any],
    data_sha256: str,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write ``run_dir/model.pt`` atomically (temp file, then rename)."""
    d = Path(run_dir)
    d.mkdir(parents=True, exist_ok=True)
    payload = {
        "format_version": FORMAT_VERSION,
        "model_name": name,
        "model_config": json.dumps(dataclasses.asdict(model.config)),  # type: ignore[call-overload]
        "train_config": json.dumps(train_config, default=str),
        "data_sha256": data_sha256,
        "extra": json.dumps(extra or {}, default=str),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
    }
    path = d / CHECKPOINT_FILE
    tmp = d / (CHECKPOINT_FILE + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(
    run_dir: str | os.PathLike[str], map_location: str | torch.device = "cpu"
) -> Checkpoint:
    """Rebuild the model of ``run_dir/model.pt``.

    Raises:
        CheckpointError: missing, corrupt, of another format, or weights that do not fit.
    """
    p = Path(run_dir)
    path = p / CHECKPOINT_FILE if p.is_dir() else p
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {str(path)!r}; train one with "
                              "`f2f train --model NAME --data FILE --out DIR`")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except (RuntimeError, EOFError, OSError, zipfile.BadZipFile, ValueError, KeyError,
            AttributeError, TypeError, ImportError, pickle.UnpicklingError) as e:
        raise CheckpointError(f"checkpoint {str(path)!r} is corrupt or not an f2f checkpoint "
                              f"({type(e).__name__}: {e}); retrain or restore it") from e
    if not isinstance(payload, dict) or payload.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {str(path)!r} has an unknown format; expected "
                              f"format_version {FORMAT_VERSION}")
    try:
        name = str(payload["model_name"])
        entry(name)
        cfg = json.loads(payload["model_config"])
        model = build_model(name, cfg)
        model.load_state_dict(payload["state_dict"], strict=True)
        train_cfg = json.loads(payload["train_config"])
        extra = json.loads(payload["extra"])
    except F2FError as e:
        raise CheckpointError(f"checkpoint {str(path)!r} does not fit this code: {e}") from e
    except (KeyError, RuntimeError, TypeError, ValueError, json.JSONDecodeError) as e:
        raise CheckpointError(f"checkpoint {str(path)!r} is incomplete or does not fit its "
                              f"model ({type(e).__name__}: {e}); retrain it") from e
    model.to(map_location).eval()
    return Checkpoint(model, name, cfg, train_cfg, str(payload["data_sha256"]), extra)
