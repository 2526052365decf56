"""FINO-Net baseline (Inceoglu et al., 2021), adapted as the paper's Sec. IV-A says.

Written from the FINO-Net paper's description and its published conv stack, without the
ConvLSTM (one frame per execution here): the RGB and "depth" images are stacked as one
input (here RGB + masked image, 6 channels) and go through three blocks of
[conv 3x3 (no padding), BN, ReLU, conv 3x3, BN, ReLU, MaxPool 2, Dropout 0.4] with
64/128/128 filters (the original drops out 0.4 after every conv block).
The audio branch (two convolutions over an MFCC sequence, then a max over time, 64
features) reads the planned waypoints instead: conv (k x 7) over (time, joint), conv (k x 1),
ReLU, global max over time. Features are concatenated, then Linear -> 1024, ReLU,
dropout 0.4 (FINO-Net's rate), Linear -> 1.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from f2f.errors import InvalidParameterError
from learn import constants as C
from learn.models.base import FailurePredictor, conv_out


@dataclasses.dataclass(frozen=True)
class FINOConfig:
    height: int = C.INPUT_HEIGHT
    width: int = C.INPUT_WIDTH
    n_waypoints: int = 32
    filters: tuple[int, int, int] = (64, 128, 128)  # FINO-Net's RGB-D stream
    audio_filters: int = 64  # FINO-Net's audio CNN width
    audio_kernel: int = 8  # temporal kernel of the waypoint ("audio") convolutions
    hidden: int = 1024
    dropout: float = 0.4  # after Linear 1024
    block_dropout: float = 0.4  # after every conv block (FINO-Net's original)


class FINONet(FailurePredictor):
    """FINO-Net without ConvLSTM: RGB+mask stream and a waypoint stream."""

    config_cls = FINOConfig

    def __init__(self, config: FINOConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or FINOConfig()
        layers: list[nn.Module] = []
        c, h, w = 6, cfg.height, cfg.width
        for f in cfg.filters:
            layers += [nn.Conv2d(c, f, 3), nn.BatchNorm2d(f), nn.ReLU(inplace=True),
                       nn.Conv2d(f, f, 3), nn.BatchNorm2d(f), nn.ReLU(inplace=True),
                       nn.MaxPool2d(2), nn.Dropout(cfg.block_dropout)]
            c = f
            h, w = (h - 4) // 2, (w - 4) // 2
        if h < 1 or w < 1:
            raise InvalidParameterError(f"input {cfg.height}x{cfg.width} too small for FINO-Net")
        self.rgbd = nn.Sequential(*layers)
        k = min(cfg.audio_kernel, cfg.n_waypoints)
        k2 = min(cfg.audio_kernel, cfg.n_waypoints - k + 1)
        if conv_out(cfg.n_waypoints - k + 1, k2, 1, 0) < 1:
            raise InvalidParameterError("n_waypoints too small for the waypoint convolutions")
        self.audio1 = nn.Conv2d(1, cfg.audio_filters, (k, 7))
        self.audio2 = nn.Conv2d(cfg.audio_filters, cfg.audio_filters, (k2, 1))
        self.linear1 = nn.Linear(c * h * w + cfg.audio_filters, cfg.hidden)
        self.dropout = nn.Dropout(cfg.dropout)
        self.linear2 = nn.Linear(cfg.hidden, 1)

    def forward(  # noqa: PLR0913
        self,
        rgb: torch.Tensor,
        mask: torch.Tensor,
        pick: torch.Tensor,
        place: torch.Tensor,
        waypoints: torch.Tensor,
    ) -> torch.Tensor:
        x = torch.flatten(self.rgbd(torch.cat([rgb, mask], dim=1)), 1)
        a = torch.relu(self.audio1(waypoints.unsqueeze(1)))  # (B,F,T',1)
        a = torch.relu(self.audio2(a)).squeeze(3).amax(dim=2)  # (B,F)
        hid = torch.relu(self.linear1(torch.cat([x, a], dim=1)))
        return self.linear2(self.dropout(hid)).squeeze(1)
