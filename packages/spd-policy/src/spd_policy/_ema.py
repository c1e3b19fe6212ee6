"""Exponential moving average of the trainable weights (the weights used for inference).

decay = 0.5 ** (1 / half_life_steps): after `half_life_steps` updates an old value's weight halves.
"""

from __future__ import annotations

import torch
from torch import nn


def ema_decay(half_life_steps: float) -> float:
    """Per-step decay for a half-life in steps (20 -> 0.96594...)."""
    return 0.5 ** (1.0 / half_life_steps)


class Ema:
    """Float32 shadow copies of a model's trainable parameters."""

    def __init__(self, model: nn.Module, half_life_steps: float = 20.0) -> None:
        self.decay = ema_decay(half_life_steps)
        self.shadow = {n: p.detach().float().clone() for n, p in model.named_parameters() if p.requires_grad}

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        """shadow <- decay * shadow + (1 - decay) * param."""
        params = dict(model.named_parameters())
        for n, s in self.shadow.items():
            s.lerp_(params[n].detach().float(), 1.0 - self.decay)

    @torch.no_grad()
    def copy_to(self, model: nn.Module) -> None:
        """Write the averaged weights into `model`."""
        params = dict(model.named_parameters())
        for n, s in self.shadow.items():
            params[n].copy_(s.to(params[n].dtype))

    def state_dict(self) -> dict[str, torch.Tensor]:
        return dict(self.shadow)

    def load_state_dict(self, sd: dict[str, torch.Tensor]) -> None:
        missing = sorted(set(self.shadow) - set(sd))
        if missing:
            from spd_policy._errors import CheckpointError

            raise CheckpointError(f"EMA state lacks {len(missing)} tensors, e.g. {missing[:5]}")
        for n, s in self.shadow.items():
            s.copy_(sd[n])
