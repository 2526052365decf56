"""The paper's Fig. 5 pipeline on one sample: AEAD first, MFP only if the frame is
abnormal (``f2f predict``: :mod:`bench.commands.predict`).
"""

from __future__ import annotations

from typing import Any

import torch

from f2f.errors import InvalidParameterError
from learn import constants as C
from learn.checkpoint import load_checkpoint
from learn.dataset import F2FDataset, collate
from learn.errors import CheckpointError
from learn.evaluate import data_config_of
from learn.models.aead import AEAD
from learn.models.base import FailurePredictor, inputs_from_batch


def predict(aead_dir: str, mfp_dir: str, data: str, index: int,
            threshold: float = 0.5) -> dict[str, Any]:
    """Decision dict: abnormal, anomaly score and threshold, failure probability, decision."""
    ae_ck, fp_ck = load_checkpoint(aead_dir), load_checkpoint(mfp_dir)
    aead, fp = ae_ck.model, fp_ck.model
    if not isinstance(aead, AEAD):
        raise CheckpointError(f"--aead {aead_dir!r} holds a {ae_ck.name!r} model, not aead")
    if not isinstance(fp, FailurePredictor):
        raise CheckpointError(f"--mfp {mfp_dir!r} holds {fp_ck.name!r}, not a failure predictor")
    if not 0 <= threshold <= 1:
        raise InvalidParameterError(
            f"--threshold {threshold} is not a probability; use a value in [0, 1]")
    ae_ds = F2FDataset(data, data_config_of(ae_ck.train_config))
    if not 0 <= index < len(ae_ds):
        raise InvalidParameterError(
            f"--index {index} is out of range: {data} has {len(ae_ds)} samples "
            f"(0..{len(ae_ds) - 1})")
    item = collate([ae_ds[index]])
    with torch.inference_mode():
        score = float(aead.anomaly_score(item[C.KEY_RGB])[0])
    thr = float(aead.threshold)
    if not thr == thr:  # NaN: never calibrated
        raise CheckpointError(f"AEAD checkpoint {aead_dir!r} has no calibrated threshold")
    out: dict[str, Any] = {
        "index": index, "data": data, "anomaly_score": score, "anomaly_threshold": thr,
        "abnormal": score > thr, "failure_probability": None, "mfp_run": False,
        "fault_type": str(ae_ds.fault_types[index]), "true_failure": bool(ae_ds.labels[index]),
    }
    if out["abnormal"]:
        fp_ds = F2FDataset(data, data_config_of(fp_ck.train_config))
        batch = collate([fp_ds[index]])
        with torch.inference_mode():
            p = float(torch.sigmoid(fp(*inputs_from_batch(batch)))[0])
        out.update(failure_probability=p, mfp_run=True,
                   decision="terminate" if p >= threshold else "proceed")
        fp_ds.close()
    else:
        out["decision"] = "proceed"
    ae_ds.close()
    return out
