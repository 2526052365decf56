"""Cui et al. (ICRA 2019) baseline, adapted as the paper's Sec. IV-A says.

Written from the paper's description: a MobileNetV2 CNN on the image, its features
flattened and concatenated with the actor's state; here the state is the planned waypoints,
encoded by an MLP (K*7 -> 128 -> 64). A fully connected layer of 4096 units and the output
layer follow. ``head="flatten"`` (registry ``cui_flatten``) flattens the 1280 x H/32 x W/32
feature map as the original does (1280 x 8 x 10 = 102400 features at 240x320, so the
4096-unit layer alone holds 419.7 M weights); ``head="pool"`` (``cui``, the default) global-
average-pools it to 1280 values first (5.5 M weights there), which trains in reasonable time
on a CPU. Both are stated wherever a result is reported.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import torch
from torch import nn

from f2f.errors import InvalidParameterError
from learn import constants as C
from learn.models.backbones import MobileNetV2
from learn.models.base import FailurePredictor, conv_out


@dataclasses.dataclass(frozen=True)
class CuiConfig:
    height: int = C.INPUT_HEIGHT
    width: int = C.INPUT_WIDTH
    n_waypoints: int = 32
    waypoint_mlp: tuple[int, ...] = (128, 64)
    hidden: int = 4096
    dropout: float = 0.5
    head: Literal["pool", "flatten"] = "pool"  # global average pool, or flatten (original)

    def __post_init__(self) -> None:
        if self.head not in ("pool", "flatten"):
            raise InvalidParameterError(f"Cui head {self.head!r} is not 'pool' or 'flatten'")


def mobilenet_hw(height: int, width: int) -> tuple[int, int]:
    """MobileNetV2's output map size: five 3x3 stride-2 pad-1 convolutions."""
    for _ in range(5):
        height, width = conv_out(height, 3, 2, 1), conv_out(width, 3, 2, 1)
    return height, width


class CuiNet(FailurePredictor):
    """MobileNetV2 on RGB + waypoint MLP, fused by FC layers."""

    config_cls = CuiConfig

    def __init__(self, config: CuiConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or CuiConfig()
        self.cnn = MobileNetV2(3)
        mlp: list[nn.Module] = [nn.Flatten(1)]
        d = cfg.n_waypoints * 7
        for h in cfg.waypoint_mlp:
            mlp += [nn.Linear(d, h), nn.ReLU(inplace=True)]
            d = h
        self.waypoints = nn.Sequential(*mlp)
        h, w = mobilenet_hw(cfg.height, cfg.width) if cfg.head == "flatten" else (1, 1)
        self.fc1 = nn.Linear(self.cnn.out_channels * h * w + d, cfg.hidden)
        self.dropout = nn.Dropout(cfg.dropout)
        self.fc2 = nn.Linear(cfg.hidden, 1)

    def forward(  # noqa: PLR0913
        self,
        rgb: torch.Tensor,
        mask: torch.Tensor,
        pick: torch.Tensor,
        place: torch.Tensor,
        waypoints: torch.Tensor,
    ) -> torch.Tensor:
        feat = self.cnn(rgb)
        img = feat.mean(dim=(2, 3)) if self.config.head == "pool" else torch.flatten(feat, 1)
        hid = torch.relu(self.fc1(torch.cat([img, self.waypoints(waypoints)], dim=1)))
        return self.fc2(self.dropout(hid)).squeeze(1)
