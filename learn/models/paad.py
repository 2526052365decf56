"""PAAD baseline (Ji et al., RA-L 2022), adapted as the paper's Sec. IV-A says.

Written from the PAAD paper's description: an image branch (ResNet-18 features, a 3x3
stride-2 conv to 64 channels, a 3x3 conv to 32, flatten, Linear -> 64), a trajectory
branch (a small CNN, here on the pick and place point images as two channels instead of
the projected path), and a supervised VAE branch whose latent mean and log-variance are the
features (here a CNN SVAE on the masked image instead of an MLP on the LiDAR scan). Image
and SVAE features attend to each other (8-head attention, residual), are concatenated with
the trajectory features, then Linear -> 128, ReLU, dropout 0.5, Linear -> 1 (horizon one).

Loss (PAAD's): BCE(prediction) + beta * KL(q(z|mask) || N(0,I)) + reconstruction MSE.
Prediction uses the latent mean and log-variance only, so it is deterministic.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from f2f.errors import InvalidParameterError
from learn import constants as C
from learn.models.backbones import ResNet18
from learn.models.base import FailurePredictor, conv_out, inputs_from_batch


@dataclasses.dataclass(frozen=True)
class PAADConfig:
    height: int = C.INPUT_HEIGHT
    width: int = C.INPUT_WIDTH
    n_waypoints: int = 32
    latent: int = 32  # SVAE latent size (PAAD: 32)
    svae_channels: tuple[int, ...] = (16, 32, 64, 64)  # CNN SVAE encoder (decoder mirrors)
    feat: int = 64  # branch feature size (PAAD: 64)
    heads: int = 8  # attention heads (PAAD: 8)
    hidden: int = 128
    dropout: float = 0.5
    beta: float = 1.0  # weight of the KL term
    recon_weight: float = 1.0  # weight of the reconstruction term


def _size_after(h: int, w: int, specs: list[tuple[int, int, int]]) -> tuple[int, int]:
    for k, s, p in specs:
        h, w = conv_out(h, k, s, p), conv_out(w, k, s, p)
    return h, w


class CNNSVAE(nn.Module):
    """Convolutional VAE on the masked image: encoder -> (mu, logvar), decoder -> image."""

    def __init__(self, cfg: PAADConfig) -> None:
        super().__init__()
        enc: list[nn.Module] = []
        c = 3
        for f in cfg.svae_channels:
            enc += [nn.Conv2d(c, f, 3, 2, 1), nn.ReLU(inplace=True)]
            c = f
        self.encoder = nn.Sequential(*enc, nn.Flatten(1))
        n = len(cfg.svae_channels)
        self.fh, self.fw = _size_after(cfg.height, cfg.width, [(3, 2, 1)] * n)
        self.c_last = c
        flat = c * self.fh * self.fw
        self.mu = nn.Linear(flat, cfg.latent)
        self.logvar = nn.Linear(flat, cfg.latent)
        self.expand = nn.Linear(cfg.latent, flat)
        dec: list[nn.Module] = []
        chans = list(cfg.svae_channels[::-1]) + [3]
        for i in range(n):
            dec += [nn.ConvTranspose2d(chans[i], chans[i + 1], 3, 2, 1, output_padding=1)]
            dec += [nn.ReLU(inplace=True)] if i < n - 1 else [nn.Sigmoid()]
        self.decoder = nn.Sequential(*dec)
        self.out_hw = (cfg.height, cfg.width)

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.encoder(x)
        return self.mu(h), self.logvar(h)

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.expand(z)).view(-1, self.c_last, self.fh, self.fw)
        y = self.decoder(h)
        return nn.functional.interpolate(y, size=self.out_hw, mode="bilinear",
                                         align_corners=False)


class PAAD(FailurePredictor):
    """PAAD with point images, RGB and a CNN SVAE on masks; horizon one."""

    config_cls = PAADConfig

    def __init__(self, config: PAADConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or PAADConfig()
        self.resnet = ResNet18(3)
        self.img_conv = nn.Sequential(nn.Conv2d(512, 64, 3, 2, 1),
                                      nn.Conv2d(64, 32, 3, padding=1), nn.ReLU(inplace=True))
        h, w = _size_after(cfg.height, cfg.width, [(7, 2, 3), (3, 2, 1)] + [(3, 2, 1)] * 3
                           + [(3, 2, 1)])
        self.img_fc = nn.Linear(32 * h * w, cfg.feat)
        self.traj = nn.Sequential(
            nn.Conv2d(2, 8, 3, 2, 1), nn.ReLU(inplace=True), nn.MaxPool2d((1, 2)),
            nn.Conv2d(8, 16, 3, 2, 1), nn.ReLU(inplace=True), nn.MaxPool2d(2),
            nn.Conv2d(16, 32, 3, 2, 1), nn.ReLU(inplace=True), nn.MaxPool2d(2), nn.Flatten(1))
        th, tw = conv_out(cfg.height, 3, 2, 1), conv_out(cfg.width, 3, 2, 1) // 2
        th, tw = conv_out(th, 3, 2, 1) // 2, conv_out(tw, 3, 2, 1) // 2
        th, tw = conv_out(th, 3, 2, 1) // 2, conv_out(tw, 3, 2, 1) // 2
        self.traj_fc = nn.Linear(32 * th * tw, cfg.feat)
        self.svae = CNNSVAE(cfg)
        self.mha = nn.MultiheadAttention(cfg.feat, cfg.heads)
        self.fc1 = nn.Linear(3 * cfg.feat, cfg.hidden)
        self.dropout = nn.Dropout(cfg.dropout)
        self.fc2 = nn.Linear(cfg.hidden, 1)
        if 2 * cfg.latent != cfg.feat:
            raise InvalidParameterError(
                "PAAD needs 2*latent == feat (mean and log-variance form one token)")

    def _predict(
        self, rgb: torch.Tensor, mask: torch.Tensor, pick: torch.Tensor, place: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        img = torch.relu(self.img_fc(torch.flatten(self.img_conv(self.resnet(rgb)), 1)))
        traj = torch.relu(self.traj_fc(self.traj(torch.cat([pick, place], dim=1))))
        mu, logvar = self.svae.encode(mask)
        tokens = torch.stack([img, torch.cat([mu, logvar], dim=1)], dim=0)  # (2,B,F)
        att, _ = self.mha(tokens, tokens, tokens, need_weights=False)
        fused = (att + tokens).permute(1, 0, 2).flatten(1)  # (B,2F)
        hid = torch.relu(self.fc1(torch.cat([fused, traj], dim=1)))
        return self.fc2(self.dropout(hid)).squeeze(1), mu, logvar

    def forward(  # noqa: PLR0913
        self,
        rgb: torch.Tensor,
        mask: torch.Tensor,
        pick: torch.Tensor,
        place: torch.Tensor,
        waypoints: torch.Tensor,
    ) -> torch.Tensor:
        return self._predict(rgb, mask, pick, place)[0]

    def loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        rgb, mask, pick, place, _ = inputs_from_batch(batch)
        logits, mu, logvar = self._predict(rgb, mask, pick, place)
        target = batch[C.KEY_LABEL].to(logits.dtype)
        bce = nn.functional.binary_cross_entropy_with_logits(logits, target)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        recon = nn.functional.mse_loss(self.svae.decode(z), mask)
        kl = -0.5 * torch.mean(torch.sum(1 + logvar - mu.pow(2) - logvar.exp(), dim=1))
        cfg = self.config
        return bce + cfg.beta * kl + cfg.recon_weight * recon, logits
