"""Every model: forward/backward shapes; MFP fast path equivalence; overfit; checkpoints."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from torch import nn

from f2f.errors import InvalidNameError, InvalidParameterError
from learn import constants as C
from learn.checkpoint import load_checkpoint, save_checkpoint
from learn.dataset import DataConfig, F2FDataset, collate
from learn.errors import CheckpointError
from learn.models import MODEL_NAMES, PREDICTOR_NAMES, build_model, example_inputs
from learn.models.mfp import MFP, MFPConfig
from learn.models.mfp_fast import FastMFP, maxpool2_nhwc
from learn.synthetic import fake_fk, write_synthetic_dataset

H, W, K = 48, 64, 8
FIELDS = {"height": H, "width": W, "n_waypoints": K}


def _batch(b: int = 3) -> dict[str, torch.Tensor]:
    x = example_inputs(b, H, W, K, seed=1)
    batch = dict(zip((C.KEY_RGB, C.KEY_MASK, C.KEY_PICK, C.KEY_PLACE, C.KEY_WAYPOINTS), x))
    batch[C.KEY_LABEL] = torch.tensor([0.0, 1.0, 1.0][:b])
    return batch


@pytest.mark.parametrize("name", PREDICTOR_NAMES)
def test_predictor_forward_backward(name: str) -> None:
    torch.manual_seed(0)
    model = build_model(name, FIELDS)
    batch = _batch()
    loss, logits = model.loss(batch)  # type: ignore[operator]
    assert logits.shape == (3,) and torch.isfinite(loss)
    loss.backward()
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    model.eval()
    p = model.predict_proba(*(batch[k] for k in (C.KEY_RGB, C.KEY_MASK, C.KEY_PICK,  # type: ignore[operator]
                                                 C.KEY_PLACE, C.KEY_WAYPOINTS)))
    assert p.shape == (3,) and ((p >= 0) & (p <= 1)).all()


def test_aead_forward_backward_and_score() -> None:
    model = build_model("aead", FIELDS)
    x = torch.rand(2, 3, H, W)
    y = model(x)
    assert y.shape == x.shape
    model.loss(x).backward()  # type: ignore[operator]
    s = model.score(x)  # type: ignore[operator]
    assert s.shape == (2,) and (s >= 0).all()
    with pytest.raises(InvalidParameterError, match="not calibrated"):
        model.is_abnormal(x)  # type: ignore[operator]


def test_ablations_switch_branches_off() -> None:
    full = build_model("mfp", FIELDS)
    rgb = build_model("mfp_rgb", FIELDS)
    no_w2i = build_model("mfp_no_w2i", FIELDS)
    assert isinstance(rgb, MFP) and rgb.branch_names == ("rgb",)
    assert set(full.branches) == {"rgb", "mask", "pick", "place"}  # type: ignore[arg-type]
    assert "waypoints" in no_w2i.branches and "pick" not in no_w2i.branches  # type: ignore[operator]
    # The RGB-only model ignores the other inputs.
    rgb.eval()
    a = _batch()
    b = dict(a, mask=torch.rand_like(a["mask"]), pick=torch.zeros_like(a["pick"]))
    assert torch.equal(rgb(*(a[k] for k in ("rgb", "mask", "pick", "place", "waypoints"))),
                       rgb(*(b[k] for k in ("rgb", "mask", "pick", "place", "waypoints"))))
    with pytest.raises(InvalidNameError, match="available"):
        build_model("nope")
    with pytest.raises(InvalidParameterError):
        MFP(MFPConfig(branches=("rgb", "depth")))


def test_released_architecture_sizes() -> None:
    m = MFP()  # 240x320 default
    for name in ("rgb", "mask", "pick", "place"):
        assert m.branches[name].flat == 640  # type: ignore[union-attr]
    assert [layer.out_features for layer in m.head if isinstance(layer, nn.Linear)] == [128, 32, 1]


@pytest.mark.parametrize(("size", "parallel"), [((240, 320), "batch"), ((H, W), "intra"),
                                                ((60, 90), "batch")])
def test_fast_mfp_computes_the_same_function(size: tuple[int, int], parallel: str) -> None:
    torch.manual_seed(0)
    h, w = size
    model = MFP(MFPConfig(height=h, width=w))
    for mod in model.modules():  # non-trivial BatchNorm statistics
        if isinstance(mod, nn.BatchNorm2d):
            mod.running_mean.uniform_(-0.5, 0.5)
            mod.running_var.uniform_(0.5, 2.0)
            mod.weight.data.uniform_(-1.5, 1.5)
            mod.bias.data.uniform_(-0.5, 0.5)
    model.eval()
    x = example_inputs(11, h, w, 32, seed=2)  # 11: not a multiple of the micro-batch
    with torch.inference_mode():
        ref = model(*x)
        fast = FastMFP(model, micro_batch=4, parallel=parallel, threads=2)(*x)  # type: ignore[arg-type]
    torch.testing.assert_close(fast, ref, atol=1e-5, rtol=1e-5)
    y = torch.randn(2, 8, 7, 9).contiguous(memory_format=torch.channels_last)
    torch.testing.assert_close(maxpool2_nhwc(y), nn.functional.max_pool2d(y, 2))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("learn_models") / "tiny.h5"
    write_synthetic_dataset(p, n=16, seed=4, height=96, width=128)
    return p


def test_overfit_16_samples(tiny: Path) -> None:
    torch.manual_seed(0)
    ds = F2FDataset(tiny, DataConfig(height=H, width=W, n_waypoints=K), fk=fake_fk)
    assert 0 < ds.labels.sum() < 16  # both classes present
    batch = collate([ds[i] for i in range(16)])
    model = MFP(MFPConfig(height=H, width=W, n_waypoints=K, dropout=0.0))
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(200):
        loss, _ = model.loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
        if losses[-1] < 0.02:
            break
    assert losses[0] > 0.3
    assert min(losses[-3:]) < 0.05


@pytest.mark.parametrize("name", ["mfp", "paad", "aead"])
def test_checkpoint_round_trip(tmp_path: Path, name: str) -> None:
    torch.manual_seed(0)
    model = build_model(name, FIELDS)
    if name == "mfp":  # non-default BN statistics must survive too
        model.branches["rgb"].conv[1].running_mean.fill_(0.3)  # type: ignore[index]
    model.eval()
    save_checkpoint(tmp_path, model, name, {"epochs": 1}, "abc", {"note": "x"})
    ck = load_checkpoint(tmp_path)
    assert ck.name == name and ck.data_sha256 == "abc" and ck.extra == {"note": "x"}
    assert not ck.model.training
    x = example_inputs(2, H, W, K, seed=5)
    with torch.no_grad():
        if name == "aead":
            torch.testing.assert_close(ck.model(x[0]), model(x[0]), rtol=0, atol=0)
        else:
            torch.testing.assert_close(ck.model(*x), model(*x), rtol=0, atol=0)


def test_corrupt_checkpoint_raises(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path)
    model = build_model("mfp_rgb", FIELDS)
    path = save_checkpoint(tmp_path, model, "mfp_rgb", {}, "h")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(tmp_path)
    path.write_bytes(b"garbage" * 10)
    with pytest.raises(CheckpointError):
        load_checkpoint(tmp_path)


def test_model_names_cover_the_paper() -> None:
    assert {"mfp", "aead", "fino", "paad", "cui", "mfp_rgb", "mfp_rgb_mask", "mfp_rgb_point",
            "mfp_no_w2i"} <= set(MODEL_NAMES)


def test_batch_parallel_matches_one_call() -> None:
    from learn.parallel import batch_parallel

    torch.manual_seed(0)
    model = build_model("cui", FIELDS).eval()
    x = example_inputs(5, H, W, K, seed=3)
    with torch.inference_mode():
        torch.testing.assert_close(batch_parallel(model, x, threads=2), model(*x),
                                   atol=1e-5, rtol=1e-5)


def test_aead_two_sided_rule_flags_low_and_high_errors() -> None:
    model = build_model("aead", FIELDS)
    err = torch.tensor([0.001, 0.01, 0.1])
    assert torch.equal(model.to_anomaly(err), err)  # type: ignore[operator]  # one-sided
    model.center.fill_(float(torch.log(torch.tensor(0.01))))  # type: ignore[operator]
    dev = model.to_anomaly(err)  # type: ignore[operator]
    torch.testing.assert_close(dev[0], dev[2])  # 10x below and 10x above: equally abnormal
    assert float(dev[1]) < 1e-6
