"""Cui et al. (ICRA 2019) baseline, adapted as the paper's Sec. IV-A says.

Written from the paper's description: a MobileNetV2 CNN on the image, its features
flattened (here after global average pooling, 1280 values) and concatenated with the actor's
state; here the state is the planned waypoints, encoded by an MLP (K*7 -> 128 -> 64). A
fully connected layer of 4096 units and the output layer follow.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from learn import constants as C
from learn.models.backbones import MobileNetV2
from learn.models.base import FailurePredictor


@dataclasses.dataclass(frozen=True)
class CuiConfig:
    height: int = C.INPUT_HEIGHT
    width: int = C.INPUT_WIDTH
    n_waypoints: int = 32
    waypoint_mlp: tuple[int, ...] = (128, 64)
    hidden: int = 4096
    dropout: float = 0.5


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
        self.fc1 = nn.Linear(self.cnn.out_channels + d, cfg.hidden)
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
        img = self.cnn(rgb).mean(dim=(2, 3))
        hid = torch.relu(self.fc1(torch.cat([img, self.waypoints(waypoints)], dim=1)))
        return self.fc2(self.dropout(hid)).squeeze(1)
