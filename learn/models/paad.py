"""PAAD baseline (Ji et al., RA-L 2022), adapted as the paper's Sec. IV-A says.

Written from the PAAD paper's description: an image branch (ResNet-18 features, a 3x3
stride-2 conv to 64 channels, a 3x3 conv to 32, flatten, Linear -> 64), a trajectory
branch (a small CNN, here on the pick and place point images as two channels instead of
the projected path), and a supervised VAE branch whose latent mean and log-variance are the
features (here a CNN SVAE on the masked image instead of an MLP on the LiDAR scan). Image
and SVAE features attend to each other (8-head attention, residual), are concatenated with
the trajectory features, then Linear -> 128, ReLU, dropout 0.5, Linear -> 1 (horizon one).

Loss, as the original's ``loss_fn`` computes it (sums over the batch, divided by B):
``(sum of squared reconstruction errors + sum of KL(q(z|mask) || N(0,I)) + alpha * sum of
BCE) / B`` with ``alpha = 0.01 x the training batches per epoch`` (the original's
``alpha = 0.01 * len(train_loader)``; the trainer passes ``n_train_batches``). Summed over
pixels, the reconstruction term is the largest by far, as in the original.
Prediction uses the latent mean and log-variance only, so it is deterministic.

Backbone. The original's image branch is the feature part of its own navigation network
(VisionNavNet: a torchvision ResNet-18 without pooling and classifier, then a 3x3 stride-2
conv 512 -> 64), pretrained on the robot's heading/distance regression and frozen by default
(``freeze_features=True``). Neither those weights nor that task exist for the Panda, and
nothing may be downloaded here, so f2f offers both readings: ``paad`` trains the whole
network from scratch, and ``paad_frozen`` (``freeze_backbone=True``) freezes ResNet-18 and
the 512 -> 64 conv after loading them from ``paad_backbone`` (:class:`PAADBackbone`: the same
layers with VisionNavNet's head, fc 64, dropout 0.5, one output), trained first on the same
f2f train split. Frozen layers keep their BatchNorm statistics (eval mode) while the rest
trains.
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
    beta: float = 1.0  # weight of the summed KL term (original: 1)
    recon_weight: float = 1.0  # weight of the summed reconstruction term (original: 1)
    alpha_per_batch: float = 0.01  # alpha = this x n_train_batches (original: 0.01)
    n_train_batches: int = 45  # training batches per epoch, set by the trainer (1440 / 32)
    freeze_backbone: bool = False  # ResNet-18 + the 512->64 conv frozen (original's default)

    @property
    def alpha(self) -> float:
        """Weight of the summed BCE term: 0.01 x batches per epoch in the original."""
        return self.alpha_per_batch * max(self.n_train_batches, 1)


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
        if cfg.freeze_backbone:
            for p in self.frozen_parameters():
                p.requires_grad_(False)

    def frozen_modules(self) -> list[nn.Module]:
        """The layers the original takes from its pretrained navigation network."""
        return [self.resnet, self.img_conv[0]]

    def frozen_parameters(self) -> list[nn.Parameter]:
        return [p for m in self.frozen_modules() for p in m.parameters()]

    def train(self, mode: bool = True) -> PAAD:
        """As ``nn.Module.train``, but a frozen backbone stays in eval mode (its BatchNorm
        statistics are part of the pretrained weights)."""
        super().train(mode)
        if self.config.freeze_backbone:
            for m in self.frozen_modules():
                m.eval()
        return self

    def init_from(self, trained: nn.Module) -> None:
        """Copy ResNet-18 and the 512->64 conv from a trained :class:`PAADBackbone`."""
        if not isinstance(trained, PAADBackbone):
            raise InvalidParameterError(
                f"PAAD takes its backbone from a PAADBackbone, not {type(trained).__name__}")
        self.resnet.load_state_dict(trained.resnet.state_dict())
        self.img_conv[0].load_state_dict(trained.down.state_dict())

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
        logits, mu, logvar = (t.float() for t in self._predict(rgb, mask, pick, place))
        target = batch[C.KEY_LABEL].to(logits.dtype)
        bce = nn.functional.binary_cross_entropy_with_logits(logits, target, reduction="sum")
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        recon = nn.functional.mse_loss(self.svae.decode(z).float(), mask, reduction="sum")
        kl = -0.5 * torch.sum(1 + logvar - mu.pow(2) - logvar.exp())
        cfg = self.config
        total = cfg.recon_weight * recon + cfg.beta * kl + cfg.alpha * bce
        return total / len(target), logits


@dataclasses.dataclass(frozen=True)
class PAADBackboneConfig:
    height: int = C.INPUT_HEIGHT
    width: int = C.INPUT_WIDTH
    n_waypoints: int = 32  # unused (the common predictor config)
    feat: int = 64  # VisionNavNet's fc width
    dropout: float = 0.5  # VisionNavNet's dropout


class PAADBackbone(FailurePredictor):
    """PAAD's pretrained image layers with VisionNavNet's head, as a failure classifier on
    RGB: ResNet-18 -> conv 3x3 s2 512->64 -> flatten -> fc 64 -> dropout 0.5 -> 1.

    The pretraining stage of ``paad_frozen`` (see the module docstring); trained with the
    same protocol as every predictor, so it is also a plain ResNet-18 baseline on RGB.
    """

    config_cls = PAADBackboneConfig

    def __init__(self, config: PAADBackboneConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or PAADBackboneConfig()
        self.resnet = ResNet18(3)
        self.down = nn.Conv2d(512, 64, 3, 2, 1)
        h, w = _size_after(cfg.height, cfg.width, [(7, 2, 3), (3, 2, 1)] + [(3, 2, 1)] * 4)
        self.fc = nn.Linear(64 * h * w, cfg.feat)
        self.dropout = nn.Dropout(cfg.dropout)
        self.out = nn.Linear(cfg.feat, 1)

    def forward(  # noqa: PLR0913
        self,
        rgb: torch.Tensor,
        mask: torch.Tensor,
        pick: torch.Tensor,
        place: torch.Tensor,
        waypoints: torch.Tensor,
    ) -> torch.Tensor:
        x = torch.flatten(self.down(self.resnet(rgb)), 1)
        return self.out(self.dropout(self.fc(x))).squeeze(1)
