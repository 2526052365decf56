"""MFP: the paper's multimodal failure predictor (Sec. III-B), and its Table III ablations.

Each branch is a small CNN, 3 x [conv 3x3 stride 2 pad 1, BatchNorm, ReLU, MaxPool 2] with
8/16/32 filters (NOTES: the released code), giving 32x4x5 = 640 features at 240x320, then
Linear 640->64 + ReLU. The branches' features are concatenated and go through
Linear -> 128 -> 32 -> 1 with ReLU and dropout 0.5. Branches (config ``branches``):

- ``rgb``: ImgCNN on the faulty image (3 channels);
- ``mask``: MaskCNN on the masked image (3 channels);
- ``pick``, ``place``: PointCNN on each Waypoints2Img dot image (1 channel each);
- ``waypoints``: Linear(K*7 -> 64) + ReLU on the raw resampled waypoints
  ("w/o Waypoints2Img" of Table III).

The ablations are the same class with branches switched off (see ``learn.models.registry``).
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from f2f.errors import InvalidParameterError
from learn import constants as C
from learn.models.base import FailurePredictor, conv_out

BRANCH_CHANNELS: dict[str, int] = {C.KEY_RGB: 3, C.KEY_MASK: 3, C.KEY_PICK: 1, C.KEY_PLACE: 1}
WAYPOINT_BRANCH = C.KEY_WAYPOINTS
ALL_BRANCHES = (*BRANCH_CHANNELS, WAYPOINT_BRANCH)


@dataclasses.dataclass(frozen=True)
class MFPConfig:
    """MFP architecture; the defaults are the released model's."""

    height: int = C.INPUT_HEIGHT  # input height [px]
    width: int = C.INPUT_WIDTH  # input width [px]
    n_waypoints: int = 32  # rows of the resampled path (only the "waypoints" branch reads it)
    branches: tuple[str, ...] = (C.KEY_RGB, C.KEY_MASK, C.KEY_PICK, C.KEY_PLACE)
    filters: tuple[int, ...] = (8, 16, 32)  # conv filters per block
    branch_features: int = 64  # per-branch Linear output
    fc_dims: tuple[int, ...] = (128, 32)  # hidden FC layers after the concatenation
    dropout: float = 0.5

    def __post_init__(self) -> None:
        bad = [b for b in self.branches if b not in ALL_BRANCHES]
        if bad or not self.branches or len(set(self.branches)) != len(self.branches):
            raise InvalidParameterError(
                f"MFP branches {list(self.branches)} invalid; choose distinct names among "
                f"{list(ALL_BRANCHES)}"
            )


def cnn_output_hw(height: int, width: int, n_blocks: int) -> tuple[int, int]:
    """Feature map size after ``n_blocks`` [conv s2 p1, maxpool 2] blocks."""
    for _ in range(n_blocks):
        height, width = conv_out(height, 3, 2, 1) // 2, conv_out(width, 3, 2, 1) // 2
    return height, width


class BranchCNN(nn.Module):
    """3 x [conv3x3 s2 p1, BN, ReLU, MaxPool2], flatten, Linear -> features, ReLU."""

    def __init__(self, in_ch: int, cfg: MFPConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = in_ch
        for f in cfg.filters:
            layers += [nn.Conv2d(c, f, 3, stride=2, padding=1), nn.BatchNorm2d(f),
                       nn.ReLU(inplace=True), nn.MaxPool2d(2)]
            c = f
        self.conv = nn.Sequential(*layers)
        h, w = cnn_output_hw(cfg.height, cfg.width, len(cfg.filters))
        if h < 1 or w < 1:
            raise InvalidParameterError(
                f"input {cfg.height}x{cfg.width} is too small for {len(cfg.filters)} blocks"
            )
        self.flat = c * h * w  # 640 at 240x320
        self.fc = nn.Linear(self.flat, cfg.branch_features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.fc(torch.flatten(self.conv(x), 1)))


class MFP(FailurePredictor):
    """Multimodal failure predictor; ``config.branches`` selects the modalities."""

    config_cls = MFPConfig

    def __init__(self, config: MFPConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or MFPConfig()
        self.branch_names = tuple(cfg.branches)
        self.branches = nn.ModuleDict()
        for name in cfg.branches:
            if name == WAYPOINT_BRANCH:
                self.branches[name] = nn.Sequential(
                    nn.Flatten(1), nn.Linear(cfg.n_waypoints * 7, cfg.branch_features),
                    nn.ReLU(inplace=True))
            else:
                self.branches[name] = BranchCNN(BRANCH_CHANNELS[name], cfg)
        head: list[nn.Module] = []
        d = cfg.branch_features * len(cfg.branches)
        for h in cfg.fc_dims:
            head += [nn.Linear(d, h), nn.ReLU(inplace=True), nn.Dropout(cfg.dropout)]
            d = h
        head.append(nn.Linear(d, 1))
        self.head = nn.Sequential(*head)

    def forward(  # noqa: PLR0913
        self,
        rgb: torch.Tensor,
        mask: torch.Tensor,
        pick: torch.Tensor,
        place: torch.Tensor,
        waypoints: torch.Tensor,
    ) -> torch.Tensor:
        inputs = {C.KEY_RGB: rgb, C.KEY_MASK: mask, C.KEY_PICK: pick, C.KEY_PLACE: place,
                  C.KEY_WAYPOINTS: waypoints}
        feats = [self.branches[n](inputs[n]) for n in self.branch_names]
        return self.head(torch.cat(feats, dim=1)).squeeze(1)
