"""Models by name: ``build_model("mfp")``, ``MODEL_NAMES``.

Every entry is a class plus fixed config fields; the Table III ablations are MFP with
branches switched off, so they share one implementation with the full model.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Literal, NamedTuple

from torch import nn

from f2f.errors import InvalidNameError
from learn import constants as C
from learn.models.aead import AEAD
from learn.models.cui import CuiNet
from learn.models.fino import FINONet
from learn.models.mfp import MFP
from learn.models.paad import PAAD, PAADBackbone
from sim.config import from_dict

Kind = Literal["predictor", "anomaly"]


class Entry(NamedTuple):
    cls: type[nn.Module]
    fixed: dict[str, Any]  # config fields this name pins (e.g. MFP branches)
    kind: Kind
    description: str
    # A model trained first, on the same split and seed, whose weights initialize part of
    # this one (``model.init_from(trained)``); "" for none.
    pretrained_by: str = ""


REGISTRY: dict[str, Entry] = {
    "mfp": Entry(MFP, {}, "predictor", "multimodal failure predictor (paper), 4 branches"),
    "mfp_rgb": Entry(MFP, {"branches": (C.KEY_RGB,)}, "predictor",
                     "ablation: RGB image only"),
    "mfp_rgb_mask": Entry(MFP, {"branches": (C.KEY_RGB, C.KEY_MASK)}, "predictor",
                          "ablation: RGB + masked image"),
    "mfp_rgb_point": Entry(MFP, {"branches": (C.KEY_RGB, C.KEY_PICK, C.KEY_PLACE)},
                           "predictor", "ablation: RGB + point images"),
    "mfp_no_w2i": Entry(MFP, {"branches": (C.KEY_RGB, C.KEY_MASK, C.KEY_WAYPOINTS)},
                        "predictor", "ablation: w/o Waypoints2Img (FC on raw waypoints)"),
    "fino": Entry(FINONet, {}, "predictor", "FINO-Net baseline without ConvLSTM"),
    "paad": Entry(PAAD, {}, "predictor",
                  "PAAD baseline (point images, RGB, CNN SVAE on masks), trained from scratch"),
    "paad_frozen": Entry(PAAD, {"freeze_backbone": True}, "predictor",
                         "PAAD with its ResNet-18 + conv frozen after paad_backbone training "
                         "(the original's default)", pretrained_by="paad_backbone"),
    "paad_backbone": Entry(PAADBackbone, {}, "predictor",
                           "PAAD's image layers + VisionNavNet head on RGB (paad_frozen's "
                           "pretraining stage)"),
    "cui": Entry(CuiNet, {}, "predictor",
                 "Cui et al. baseline (MobileNetV2, global-average-pooled, + waypoint MLP)"),
    "cui_flatten": Entry(CuiNet, {"head": "flatten"}, "predictor",
                         "Cui et al. with the original's flattened MobileNetV2 features"),
    "aead": Entry(AEAD, {}, "anomaly", "autoencoder anomaly detector (clean images only)"),
}
MODEL_NAMES: tuple[str, ...] = tuple(REGISTRY)
PREDICTOR_NAMES: tuple[str, ...] = tuple(n for n, e in REGISTRY.items() if e.kind == "predictor")
BASELINE_NAMES: tuple[str, ...] = ("fino", "paad", "cui")


def entry(name: str) -> Entry:
    if name not in REGISTRY:
        raise InvalidNameError(f"unknown model {name!r}; available: {list(MODEL_NAMES)}")
    return REGISTRY[name]


def build_config(name: str, fields: dict[str, Any] | None = None) -> Any:
    """The config of model ``name``: defaults, then ``fields`` (only those it has), pinned."""
    e = entry(name)
    cfg_cls = e.cls.config_cls  # type: ignore[attr-defined]
    valid = {f.name for f in dataclasses.fields(cfg_cls)}
    data = {k: v for k, v in (fields or {}).items() if k in valid}
    data.update(e.fixed)
    return from_dict(cfg_cls, data)


def build_model(name: str, fields: dict[str, Any] | None = None) -> nn.Module:
    """A fresh model ``name`` with config ``fields`` (unknown fields of other models ignored)."""
    return entry(name).cls(build_config(name, fields))  # type: ignore[call-arg]
