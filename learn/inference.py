"""Inference forms of any predictor, for like-for-like speed comparisons.

Each form computes the same function as ``model.eval()`` and changes only how it runs; the
same form is applied to every model, so a ratio between two models compares architectures,
not optimisation effort:

- ``eager``: the module as built (NCHW), torch's intra-op threads;
- ``eager_channels_last``: module and inputs in channels_last (NHWC) memory;
- ``optimised``: BatchNorm folded into the preceding convolutions (``torch.fx``'s
  ``fuse``), channels_last, and on CPU the batch split over single-threaded workers
  (``learn.parallel``);
- ``compiled``: ``torch.compile`` (inductor) of the BN-folded channels_last module.

``FastMFP`` (``learn.models.mfp_fast``) is an MFP-only schedule on top of these (micro-
batches, ReLU after pooling, pooling as strided maxima); benchmarks list it apart.

    fn = inference_form(model, "optimised", inputs)   # a no-argument callable
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable
from typing import Any, Literal

import torch
from torch import nn
from torch.fx.experimental.optimization import fuse

from f2f.errors import InvalidParameterError
from learn.models.mfp_fast import channels_last
from learn.parallel import batch_parallel

Form = Literal["eager", "eager_channels_last", "optimised", "compiled"]
FORMS: tuple[str, ...] = ("eager", "eager_channels_last", "optimised", "compiled")
APPLIED: dict[str, str] = {
    "eager": "none (NCHW, intra-op threads)",
    "eager_channels_last": "channels_last",
    "optimised": "BN folding + channels_last + batch-parallel workers (CPU)",
    "compiled": "torch.compile (inductor) of BN folding + channels_last",
}


def fold_batchnorm(model: nn.Module) -> nn.Module:
    """A copy of ``model`` (eval mode) with every BatchNorm that follows a convolution folded
    into it (``torch.fx.experimental.optimization.fuse``).

    Raises:
        InvalidParameterError: the model is in training mode.
    """
    if model.training:
        raise InvalidParameterError("fold BatchNorm only in eval mode (model.eval())")
    return fuse(copy.deepcopy(model))


def inference_form(model: nn.Module, form: str, inputs: tuple[torch.Tensor, ...]
                   ) -> Callable[[], Any]:
    """A callable running ``model`` (eval mode) on ``inputs`` in inference ``form``."""
    if form not in FORMS:
        raise InvalidParameterError(f"unknown inference form {form!r}; choose from {FORMS}")
    model = model.eval()
    if form == "eager":
        return functools.partial(model, *inputs)
    xc = tuple(channels_last(t) for t in inputs)
    if form == "eager_channels_last":
        m_cl = copy.deepcopy(model).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        return functools.partial(m_cl, *xc)
    folded = fold_batchnorm(model).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    if form == "compiled":
        return functools.partial(torch.compile(folded, dynamic=False), *xc)
    if xc[0].device.type == "cpu":
        return functools.partial(batch_parallel, folded, xc)
    return functools.partial(folded, *xc)
