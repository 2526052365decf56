"""f2f failure predictors and the anomaly detector, one module per model.

    from learn.models import build_model, MODEL_NAMES
    model = build_model("mfp", {"height": 240, "width": 320})
"""

from learn.models.aead import AEAD, AEADConfig
from learn.models.base import FailurePredictor, example_inputs, inputs_from_batch
from learn.models.cui import CuiConfig, CuiNet
from learn.models.fino import FINOConfig, FINONet
from learn.models.mfp import MFP, MFPConfig
from learn.models.paad import PAAD, PAADConfig
from learn.models.registry import (
    BASELINE_NAMES,
    MODEL_NAMES,
    PREDICTOR_NAMES,
    build_config,
    build_model,
    entry,
)

__all__ = [
    "AEAD", "AEADConfig", "BASELINE_NAMES", "CuiConfig", "CuiNet", "FINOConfig", "FINONet",
    "FailurePredictor", "MFP", "MFPConfig", "MODEL_NAMES", "PAAD", "PAADConfig",
    "PREDICTOR_NAMES", "build_config", "build_model", "entry", "example_inputs",
    "inputs_from_batch",
]
