"""What every f2f failure predictor shares: its inputs, its loss, its config.

A failure predictor maps one sample's modalities to the logit of "this execution fails".
All predictors take the same five tensors (unused ones are ignored), so training,
evaluation and benchmarks treat them alike::

    logits = model(rgb, mask, pick, place, waypoints)   # (B,)
    loss, logits = model.loss(batch)                    # BCE (+ model-specific terms)
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import torch
from torch import nn

from learn import constants as C

INPUT_KEYS: tuple[str, ...] = (C.KEY_RGB, C.KEY_MASK, C.KEY_PICK, C.KEY_PLACE, C.KEY_WAYPOINTS)


def conv_out(size: int, kernel: int, stride: int, padding: int) -> int:
    """Output length of a convolution or pooling along one axis (floor mode)."""
    return (size + 2 * padding - kernel) // stride + 1


def inputs_from_batch(
    batch: dict[str, torch.Tensor], device: torch.device | str | None = None
) -> tuple[torch.Tensor, ...]:
    """The five model inputs of a collated batch, in forward() order, on ``device``."""
    if device is None:
        return tuple(batch[k] for k in INPUT_KEYS)
    return tuple(batch[k].to(device, non_blocking=True) for k in INPUT_KEYS)


def example_inputs(
    batch_size: int, height: int, width: int, n_waypoints: int, seed: int = 0
) -> tuple[torch.Tensor, ...]:
    """Random inputs of the right shapes (benchmarks, tests, tracing)."""
    g = torch.Generator().manual_seed(seed)
    rgb = torch.rand(batch_size, 3, height, width, generator=g)
    mask = torch.rand(batch_size, 3, height, width, generator=g)
    pick = (torch.rand(batch_size, 1, height, width, generator=g) > 0.999).float()
    place = (torch.rand(batch_size, 1, height, width, generator=g) > 0.999).float()
    wp = torch.randn(batch_size, n_waypoints, 7, generator=g)
    return rgb, mask, pick, place, wp


class FailurePredictor(nn.Module):
    """Base class: ``forward`` returns failure logits (B,); ``loss`` the training loss."""

    config_cls: ClassVar[type]
    config: Any

    def forward(  # noqa: PLR0913
        self,
        rgb: torch.Tensor,
        mask: torch.Tensor,
        pick: torch.Tensor,
        place: torch.Tensor,
        waypoints: torch.Tensor,
    ) -> torch.Tensor:
        raise NotImplementedError

    def loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean BCE loss, logits) on a collated batch (on this model's device)."""
        logits = self(*inputs_from_batch(batch)).float()  # float32 under autocast too
        target = batch[C.KEY_LABEL].to(logits.dtype)
        return nn.functional.binary_cross_entropy_with_logits(logits, target), logits

    def init_from(self, trained: nn.Module) -> None:
        """Take weights from the model this one's registry entry names as ``pretrained_by``."""
        raise NotImplementedError(f"{type(self).__name__} takes no pretrained part")

    @torch.no_grad()
    def predict_proba(self, *inputs: torch.Tensor) -> torch.Tensor:
        """Failure probabilities (B,) in [0,1]: the sigmoid of the logits."""
        return torch.sigmoid(self(*inputs))

    def config_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self.config)
