"""The baselines against their published architectures: shapes, parameter counts, losses.

Counts are re-derived here from the documented layer lists (docs/models.md, the papers and
the original code), independently of the model code; the models are built on the meta
device, so the 240x320 sizes cost no memory or compute.
"""

from __future__ import annotations

import pytest
import torch
from torch import nn

from f2f.errors import InvalidParameterError
from learn import constants as C
from learn.models import build_model, entry, example_inputs
from learn.models.backbones import MobileNetV2, ResNet18
from learn.models.fino import FINONet
from learn.models.paad import PAAD, PAADBackbone, PAADConfig


def conv(cin: int, cout: int, k: int | tuple[int, int], bias: bool = True) -> int:
    kh, kw = (k, k) if isinstance(k, int) else k
    return cout * cin * kh * kw + (cout if bias else 0)


def lin(i: int, o: int) -> int:
    return i * o + o


def bn(c: int) -> int:
    return 2 * c


def n_params(m: nn.Module, trainable: bool = False) -> int:
    return sum(p.numel() for p in m.parameters() if p.requires_grad or not trainable)


def meta(name: str, **fields: object) -> nn.Module:
    with torch.device("meta"):
        return build_model(name, dict(fields))


def test_published_backbones_have_torchvision_parameter_counts() -> None:
    """torchvision's resnet18 (11,689,512) and mobilenet_v2 (3,504,872) minus their
    classifiers (Linear 512->1000, Linear 1280->1000)."""
    with torch.device("meta"):
        assert n_params(ResNet18(3)) == 11_689_512 - lin(512, 1000)
        assert n_params(MobileNetV2(3)) == 3_504_872 - lin(1280, 1000)


def test_mfp_released_size() -> None:
    branch3 = conv(3, 8, 3) + bn(8) + conv(8, 16, 3) + bn(16) + conv(16, 32, 3) + bn(32)
    branch1 = branch3 - conv(3, 8, 3) + conv(1, 8, 3)
    fc = lin(32 * 4 * 5, 64)
    head = lin(256, 128) + lin(128, 32) + lin(32, 1)
    assert n_params(meta("mfp")) == 2 * (branch3 + fc) + 2 * (branch1 + fc) + head == 225_441


def test_fino_blocks_shapes_dropout_and_count() -> None:
    m = meta("fino")
    assert isinstance(m, FINONet)
    x = torch.empty(2, 6, 240, 320, device="meta")
    assert m.rgbd(x).shape == (2, 128, 26, 36)  # (240-4)/2=118, 57, 26; (320-4)/2=158, 77, 36
    drops = [d for d in m.rgbd if isinstance(d, nn.Dropout)]
    assert [d.p for d in drops] == [0.4, 0.4, 0.4]  # one after every conv block
    assert all(isinstance(m.rgbd[i - 1], nn.MaxPool2d) for i, d in enumerate(m.rgbd)
               if isinstance(d, nn.Dropout))
    stream = (conv(6, 64, 3) + bn(64) + conv(64, 64, 3) + bn(64) + conv(64, 128, 3) + bn(128)
              + 2 * (conv(128, 128, 3) + bn(128)) + conv(128, 128, 3) + bn(128))
    audio = conv(1, 64, (8, 7)) + conv(64, 64, (8, 1))
    fc = lin(128 * 26 * 36 + 64, 1024) + lin(1024, 1)
    assert n_params(m) == stream + audio + fc == 123_345_793


def test_cui_pool_and_flatten_heads() -> None:
    mobilenet = 3_504_872 - lin(1280, 1000)
    mlp = lin(32 * 7, 128) + lin(128, 64)
    pool, flat = meta("cui"), meta("cui_flatten")
    assert n_params(pool) == mobilenet + mlp + lin(1280 + 64, 4096) + lin(4096, 1)
    # The original flattens MobileNetV2's 1280 x 8 x 10 map at 240x320.
    assert n_params(flat) == mobilenet + mlp + lin(1280 * 8 * 10 + 64, 4096) + lin(4096, 1)
    x = example_inputs(2, 64, 96, 32, seed=0)
    small = build_model("cui_flatten", {"height": 64, "width": 96}).eval()
    assert small.fc1.in_features == 1280 * 2 * 3 + 64  # type: ignore[union-attr]
    with torch.no_grad():
        assert small(*x).shape == (2,)
    with pytest.raises(InvalidParameterError, match="flatten"):
        build_model("cui", {"head": "mean"})


def test_paad_shapes_and_count() -> None:
    m = meta("paad")
    assert isinstance(m, PAAD)
    rgb = torch.empty(2, 3, 240, 320, device="meta")
    assert m.img_conv(m.resnet(rgb)).shape == (2, 32, 4, 5)  # the original's 4x5 map, 640
    resnet = 11_689_512 - lin(512, 1000)
    image = conv(512, 64, 3) + conv(64, 32, 3) + lin(32 * 4 * 5, 64)
    traj = conv(2, 8, 3) + conv(8, 16, 3) + conv(16, 32, 3) + lin(32 * 7 * 5, 64)
    enc = conv(3, 16, 3) + conv(16, 32, 3) + conv(32, 64, 3) + conv(64, 64, 3)
    flat = 64 * 15 * 20
    svae = enc + 2 * lin(flat, 32) + lin(32, flat) + (conv(64, 64, 3) + conv(64, 32, 3)
                                                      + conv(32, 16, 3) + conv(16, 3, 3))
    mha = 3 * 64 * 64 + 3 * 64 + lin(64, 64)
    head = lin(192, 128) + lin(128, 1)
    assert n_params(m) == resnet + image + traj + svae + mha + head == 13_633_580
    frozen = meta("paad_frozen")
    assert n_params(frozen, trainable=True) == n_params(m) - resnet - conv(512, 64, 3)
    assert entry("paad_frozen").pretrained_by == "paad_backbone"
    bb = meta("paad_backbone")
    assert n_params(bb) == resnet + conv(512, 64, 3) + lin(64 * 4 * 5, 64) + lin(64, 1)


H, W = 64, 96
FIELDS = {"height": H, "width": W, "n_waypoints": 8}


def _batch(b: int = 4) -> dict[str, torch.Tensor]:
    x = example_inputs(b, H, W, 8, seed=3)
    batch = dict(zip((C.KEY_RGB, C.KEY_MASK, C.KEY_PICK, C.KEY_PLACE, C.KEY_WAYPOINTS), x))
    batch[C.KEY_LABEL] = torch.tensor([0.0, 1.0, 1.0, 0.0][:b])
    return batch


def test_paad_loss_is_the_originals_sum_over_batch() -> None:
    """(sum recon SE + sum KL + alpha * sum BCE) / B with alpha = 0.01 * batches/epoch."""
    torch.manual_seed(0)
    m = PAAD(PAADConfig(**FIELDS, n_train_batches=90))  # type: ignore[arg-type]
    assert m.config.alpha == pytest.approx(0.9)
    batch = _batch()
    torch.manual_seed(1)
    loss, logits = m.loss(batch)
    torch.manual_seed(1)
    lg, mu, logvar = m._predict(batch["rgb"], batch["mask"], batch["pick"], batch["place"])
    z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
    recon = ((m.svae.decode(z) - batch["mask"]) ** 2).sum()
    kl = -0.5 * (1 + logvar - mu**2 - logvar.exp()).sum()
    p = torch.sigmoid(lg)
    y = batch["label"]
    bce = -(y * torch.log(p) + (1 - y) * torch.log(1 - p)).sum()
    torch.testing.assert_close(loss, (recon + kl + 0.9 * bce) / 4, rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(logits, lg)
    # Summed over 3 x 64 x 96 pixels, reconstruction dominates, as in the original.
    assert recon > 100 * kl.abs()


def test_paad_frozen_backbone_takes_trained_weights_and_stays_fixed() -> None:
    torch.manual_seed(0)
    bb = PAADBackbone(build_model("paad_backbone", FIELDS).config)
    for mod in bb.modules():
        if isinstance(mod, nn.BatchNorm2d):
            mod.running_mean.uniform_(-0.5, 0.5)
    m = build_model("paad_frozen", FIELDS)
    assert isinstance(m, PAAD)
    m.init_from(bb)
    for a, b in zip(bb.resnet.state_dict().values(), m.resnet.state_dict().values()):
        assert torch.equal(a, b)
    assert torch.equal(m.img_conv[0].weight, bb.down.weight)
    before = {k: v.clone() for k, v in m.state_dict().items()}
    opt = torch.optim.Adam([p for p in m.parameters() if p.requires_grad], lr=1e-2)
    m.train()
    assert not m.resnet.training and m.fc1.training
    loss, _ = m.loss(_batch())
    loss.backward()
    opt.step()
    after = m.state_dict()
    frozen = [k for k in after if k.startswith(("resnet.", "img_conv.0."))]
    assert frozen and all(torch.equal(before[k], after[k]) for k in frozen)  # BN stats too
    assert not torch.equal(before["fc1.weight"], after["fc1.weight"])
    with pytest.raises(InvalidParameterError, match="PAADBackbone"):
        m.init_from(build_model("mfp", FIELDS))
    with pytest.raises(NotImplementedError):
        build_model("mfp", FIELDS).init_from(bb)  # type: ignore[operator]
