"""Every inference form computes the same function as eager, for every predictor."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from torch import nn

from bench.cli import main as f2f
from f2f.errors import InvalidParameterError
from learn.inference import fold_batchnorm, inference_form
from learn.models import build_model, example_inputs

H, W = 48, 64


@pytest.mark.parametrize("name", ["mfp", "fino", "paad", "cui"])
def test_optimised_form_equals_eager(name: str) -> None:
    torch.manual_seed(0)
    model = build_model(name, {"height": H, "width": W})
    for m in model.modules():  # non-trivial BatchNorm statistics
        if isinstance(m, nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
    model.eval()
    x = example_inputs(5, H, W, 32, seed=1)
    folded = fold_batchnorm(model)
    assert not any(isinstance(m, nn.BatchNorm2d) for m in folded.modules())
    with torch.inference_mode():
        ref = model(*x)
        for form in ("eager_channels_last", "optimised"):
            torch.testing.assert_close(inference_form(model, form, x)(), ref,
                                       atol=1e-5, rtol=1e-4)
    with pytest.raises(InvalidParameterError, match="eval"):
        fold_batchnorm(model.train())
    with pytest.raises(InvalidParameterError, match="form"):
        inference_form(model, "turbo", x)


def test_bench_models_ratios_are_like_for_like(tmp_path: Path) -> None:
    out = tmp_path / "m.json"
    assert f2f(["bench", "models", "--models", "mfp", "cui", "--height", str(H), "--width",
                str(W), "--batch-size", "4", "--batches", "1", "--cpu-only", "--json",
                str(out)]) == 0
    s = json.loads(out.read_text())
    forms = {(r["model"], r["form"]) for r in s["rows"]}
    assert {("mfp", "eager"), ("cui", "optimised"), ("mfp", "fast_mfp (MFP-only)")} <= forms
    assert set(s["ratios"]) == {"cpu/eager", "cpu/eager_channels_last", "cpu/optimised"}
    assert all(r["max_abs_diff"] < 1e-4 for r in s["rows"])
