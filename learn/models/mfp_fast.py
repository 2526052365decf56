"""A fast CPU inference form of a trained MFP that computes the same function.

Measured on the project's 2-core CPU (bench/bench_models.py, ``docs/models.md``): the plain
eager MFP takes 200-400 ms per batch of 64 at 240x320, almost all of it in the first block
of each branch (a 3x3 stride-2 conv writing 64x8x120x160 floats, then BatchNorm, ReLU and
MaxPool each passing over that 39 MB tensor). This module keeps the model's arithmetic and
changes only how it is scheduled:

1. BatchNorm (eval) folded into the preceding conv's weights and bias (same affine map).
2. channels_last (NHWC) memory: oneDNN's fast path for 3-channel convolutions; 1-channel
   images are re-strided as NHWC without a copy (same bytes).
3. ReLU after MaxPool instead of before: max and ReLU commute exactly (ReLU is monotone),
   and the ReLU then runs on a 4x smaller tensor.
4. MaxPool 2x2 as two elementwise maxima over strided views of the NHWC tensor (exact),
   which is ~5x faster here than ``max_pool2d`` on 8-channel NHWC maps.
5. Micro-batches (default 8 samples) through the conv blocks, so the first block's output
   stays in cache instead of going to DRAM.
6. Batch parallelism (default): the batch is cut into one contiguous part per CPU thread
   and each part runs single-threaded in its own worker thread (ops release the GIL).
   oneDNN's intra-op threading instead pays a fork/join per op, ~400 ops per batch; on a
   shared, oversubscribed CPU every join can wait a scheduler slice (measured at load 8 on
   2 cores: 2570 ms per batch intra-op vs 186 ms batch-parallel). Rows are independent, so
   the outputs are the same.

Outputs match the eager model to float rounding (tested to 1e-5). Usage::

    fast = FastMFP(model.eval())
    with torch.inference_mode():
        logits = fast(rgb, mask, pick, place, waypoints)
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

from f2f.errors import InvalidParameterError
from learn import constants as C
from learn.models.mfp import MFP, WAYPOINT_BRANCH, BranchCNN
from learn.parallel import batch_parallel


def channels_last(x: torch.Tensor) -> torch.Tensor:
    """``x`` (B,C,H,W) in NHWC memory; a 1-channel tensor is re-strided without a copy."""
    if x.dim() != 4:
        return x
    b, c, h, w = x.shape
    if c == 1:
        x = x.contiguous()
        return x.as_strided(x.shape, (h * w, 1, w, 1))
    return x.contiguous(memory_format=torch.channels_last)


def maxpool2_nhwc(y: torch.Tensor) -> torch.Tensor:
    """MaxPool 2x2 stride 2 (floor mode) of an NHWC-strided (B,C,H,W) tensor, exact."""
    b, c, h, w = y.shape
    h2, w2 = h // 2, w // 2
    a = y.permute(0, 2, 3, 1)  # (B,H,W,C) view; contiguous when y is channels_last
    if h != 2 * h2 or w != 2 * w2:
        a = a[:, : 2 * h2, : 2 * w2]
    a = a.reshape(b, h2, 2, w2, 2 * c)
    a = torch.maximum(a[:, :, 0], a[:, :, 1])  # rows
    a = torch.maximum(a[..., :c], a[..., c:])  # columns
    return a.permute(0, 3, 1, 2)


def fold_bn(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> tuple[torch.Tensor, torch.Tensor]:
    """Weights and bias of ``bn(conv(x))`` (eval statistics) as one convolution."""
    if bn.running_var is None or bn.running_mean is None:
        raise InvalidParameterError("BatchNorm without running statistics cannot be folded")
    scale = (bn.weight if bn.weight is not None else torch.ones_like(bn.running_var)) / \
        torch.sqrt(bn.running_var + bn.eps)
    shift = bn.bias if bn.bias is not None else torch.zeros_like(bn.running_mean)
    bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
    w = (conv.weight * scale[:, None, None, None]).detach()
    b = ((bias - bn.running_mean) * scale + shift).detach()
    return w.contiguous(memory_format=torch.channels_last), b.contiguous()


class _FastBranch(nn.Module):
    def __init__(self, branch: BranchCNN, micro_batch: int) -> None:
        super().__init__()
        seq = list(branch.conv)
        self.micro_batch = micro_batch
        self.weights: list[tuple[torch.Tensor, torch.Tensor]] = []
        for i in range(0, len(seq), 4):
            conv, bn = seq[i], seq[i + 1]
            if not (isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d)):
                raise InvalidParameterError("unexpected MFP branch layout")
            self.weights.append(fold_bn(conv, bn))
        self.fc_w = branch.fc.weight.detach()
        self.fc_b = branch.fc.bias.detach()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = channels_last(x)
        outs = []
        for xc in x.split(self.micro_batch):
            y = xc
            for w, b in self.weights:
                y = torch.relu_(maxpool2_nhwc(F.conv2d(y, w, b, stride=2, padding=1)))
            outs.append(y)
        y = torch.cat(outs) if len(outs) > 1 else outs[0]
        return torch.relu(F.linear(torch.flatten(y, 1), self.fc_w, self.fc_b))


class FastMFP(nn.Module):
    """Inference-only MFP with the same outputs (logits) as ``model.eval()``."""

    def __init__(self, model: MFP, micro_batch: int = 8,
                 parallel: Literal["batch", "intra"] = "batch", threads: int = 0) -> None:
        """``parallel``: "batch" splits the batch over ``threads`` single-threaded workers
        (0: ``torch.get_num_threads()`` at call time); "intra" uses torch's own threads."""
        super().__init__()
        if parallel not in ("batch", "intra"):
            raise InvalidParameterError(f"parallel {parallel!r} is not 'batch' or 'intra'")
        self.parallel = parallel
        self.threads = threads
        if model.training:
            raise InvalidParameterError("FastMFP needs model.eval() (BatchNorm statistics)")
        if micro_batch < 1:
            raise InvalidParameterError("micro_batch must be >= 1")
        self.branch_names = model.branch_names
        self.fast: dict[str, nn.Module] = {}
        for name in self.branch_names:
            br = model.branches[name]
            self.fast[name] = br if name == WAYPOINT_BRANCH else _FastBranch(
                br, micro_batch)  # type: ignore[arg-type]
        self.head = model.head

    @torch.no_grad()
    def forward(  # noqa: PLR0913
        self,
        rgb: torch.Tensor,
        mask: torch.Tensor,
        pick: torch.Tensor,
        place: torch.Tensor,
        waypoints: torch.Tensor,
    ) -> torch.Tensor:
        xs = (rgb, mask, pick, place, waypoints)
        if self.parallel == "intra":
            return self._forward(*xs)
        return batch_parallel(self._forward, xs, self.threads)

    def _forward(  # noqa: PLR0913
        self,
        rgb: torch.Tensor,
        mask: torch.Tensor,
        pick: torch.Tensor,
        place: torch.Tensor,
        waypoints: torch.Tensor,
    ) -> torch.Tensor:
        inputs = {C.KEY_RGB: rgb, C.KEY_MASK: mask, C.KEY_PICK: pick, C.KEY_PLACE: place,
                  WAYPOINT_BRANCH: waypoints}
        feats = [self.fast[n](inputs[n]) for n in self.branch_names]
        return self.head(torch.cat(feats, dim=1)).squeeze(1)
