"""AEAD: the autoencoder anomaly detector of the paper (Sec. III-B 1).

A symmetric convolutional autoencoder: the encoder has three 3x3 convolutions (stride 2,
ReLU) and a linear map to a 32-d latent vector ``z``; the decoder mirrors it (a linear map
back to the feature map, three 3x3 transposed convolutions, sigmoid output). It is trained
on clean images only with pixel MSE; a frame is abnormal when its reconstruction error
exceeds a threshold chosen on validation data (see ``learn.train``).

Usage::

    ae = AEAD(AEADConfig(height=240, width=320))
    err = ae.score(images)        # (B,) per-frame mean squared reconstruction error
    abnormal = err > threshold
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from f2f.errors import InvalidParameterError
from learn import constants as C


@dataclasses.dataclass(frozen=True)
class AEADConfig:
    """AEAD architecture."""

    height: int = C.INPUT_HEIGHT  # input height [px], divisible by 8
    width: int = C.INPUT_WIDTH  # input width [px], divisible by 8
    channels: tuple[int, int, int] = (16, 32, 32)  # encoder conv filters (decoder mirrors)
    latent: int = 32  # dimension of z (paper: 32)

    def __post_init__(self) -> None:
        if self.height % 8 or self.width % 8:
            raise InvalidParameterError(
                f"AEAD input {self.height}x{self.width} must be divisible by 8 (3 stride-2 convs)"
            )


class AEAD(nn.Module):
    """Convolutional autoencoder with a 32-d bottleneck; ``score`` gives anomaly scores."""

    config_cls = AEADConfig
    threshold: torch.Tensor  # () threshold on anomaly_score(); NaN until calibrated
    center: torch.Tensor  # () median log error of clean frames (two-sided rule); NaN: one-sided

    def __init__(self, config: AEADConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or AEADConfig()
        c1, c2, c3 = cfg.channels
        self.fh, self.fw = cfg.height // 8, cfg.width // 8
        self.encoder = nn.Sequential(
            nn.Conv2d(3, c1, 3, stride=2, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(c1, c2, 3, stride=2, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(c2, c3, 3, stride=2, padding=1), nn.ReLU(inplace=True),
            nn.Flatten(1), nn.Linear(c3 * self.fh * self.fw, cfg.latent),
        )
        self.expand = nn.Linear(cfg.latent, c3 * self.fh * self.fw)
        self.decoder = nn.Sequential(
            nn.ConvTranspose2d(c3, c2, 3, stride=2, padding=1, output_padding=1),
            nn.ReLU(inplace=True),
            nn.ConvTranspose2d(c2, c1, 3, stride=2, padding=1, output_padding=1),
            nn.ReLU(inplace=True),
            nn.ConvTranspose2d(c1, 3, 3, stride=2, padding=1, output_padding=1),
            nn.Sigmoid(),
        )
        # Threshold on the reconstruction error, set by training on validation data.
        self.register_buffer("threshold", torch.tensor(float("nan")))
        # Two-sided rule (an f2f extension): |log error - center| > threshold flags frames
        # that reconstruct unusually badly (noise) or unusually well (blur).
        self.register_buffer("center", torch.tensor(float("nan")))

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """(B,3,H,W) in [0,1] -> (B, latent)."""
        return self.encoder(x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Reconstruction (B,3,H,W) of images (B,3,H,W) in [0,1]."""
        z = self.encoder(x)
        h = torch.relu(self.expand(z)).view(-1, self.config.channels[2], self.fh, self.fw)
        return self.decoder(h)

    def loss(self, x: torch.Tensor) -> torch.Tensor:
        """Mean pixel MSE of the reconstruction."""
        return nn.functional.mse_loss(self(x).float(), x)

    @torch.no_grad()
    def score(self, x: torch.Tensor) -> torch.Tensor:
        """Per-frame anomaly score: mean squared reconstruction error (B,)."""
        return (self(x) - x).pow(2).flatten(1).mean(1)

    def to_anomaly(self, err: torch.Tensor) -> torch.Tensor:
        """Reconstruction errors -> anomaly scores under the calibrated rule."""
        if torch.isfinite(self.center):
            return (torch.log(err.clamp_min(1e-12)) - self.center).abs()
        return err

    @torch.no_grad()
    def anomaly_score(self, x: torch.Tensor) -> torch.Tensor:
        """(B,) the score compared with the threshold (error, or its log-deviation)."""
        return self.to_anomaly(self.score(x))

    @torch.no_grad()
    def is_abnormal(self, x: torch.Tensor) -> torch.Tensor:
        """(B,) bool: anomaly score above the calibrated threshold."""
        if not torch.isfinite(self.threshold):
            raise InvalidParameterError(
                "AEAD threshold is not calibrated; train it with `f2f train --model aead`"
            )
        return self.anomaly_score(x) > self.threshold
