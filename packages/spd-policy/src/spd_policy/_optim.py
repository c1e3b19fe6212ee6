"""Optimisers: Muon for the 2-D weight matrices of the trunk, AdamW for every other trainable tensor.

"Trunk" means the transformer blocks of both streams (`blocks.*`, base and action expert) and the
camera cross-attention blocks (`xattn.*`, `pool.*`): their 2-D hidden matrices are what Muon's
orthogonalised update is made for. Input/output projections (which act like embeddings and heads),
the flow MLPs, norms, biases, learned queries and the patch-position table go to AdamW, as in
modded-nanogpt. A frozen (DINOv3) encoder is in neither; the trainable conv encoder
(`VisionConfig(provider="conv")`) goes to AdamW with the rest (its 4-D kernels with weight decay, its
GroupNorm parameters without).

Muon's learning-rate adjustment: the default `adjust_lr_fn="match_rms_adamw"` (Moonshot's
"Muon is scalable" rule, lr * 0.2 * sqrt(max(A, B))) scales each update to the RMS an AdamW update
would have, so one learning rate (1e-3) and one weight decay (0.1) serve both optimisers, and the
decay means the same thing for both; "original" (Keller Jordan's max(1, A/B)^0.5) would need its own,
larger learning rate.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

MUON_PREFIXES = ("blocks.", "xattn.", "pool.")
ADJUST_LR_FNS = ("match_rms_adamw", "original")


@dataclasses.dataclass
class OptimConfig:
    lr: float = 1e-3  # constant
    weight_decay: float = 0.1
    muon_momentum: float = 0.95
    muon_adjust_lr_fn: str = "match_rms_adamw"  # see the module docstring
    adam_betas: tuple[float, float] = (0.9, 0.95)
    adam_eps: float = 1e-8
    grad_clip_norm: float = 1.0


def split_parameters(model: nn.Module) -> tuple[dict[str, nn.Parameter], dict[str, nn.Parameter]]:
    """-> (muon, adamw) dicts name -> parameter over all trainable parameters, disjoint."""
    muon, adamw = {}, {}
    for name, p in model.named_parameters():
        if not p.requires_grad:
            continue
        if p.ndim == 2 and name.startswith(MUON_PREFIXES):
            muon[name] = p
        else:
            adamw[name] = p
    return muon, adamw


def build_optimizers(model: nn.Module, cfg: OptimConfig) -> list[torch.optim.Optimizer]:
    """[Muon, AdamW] over the split of :func:`split_parameters`. Norms and biases get no weight decay."""
    if cfg.muon_adjust_lr_fn not in ADJUST_LR_FNS:
        from spd_policy._errors import UnknownChoiceError

        raise UnknownChoiceError("muon_adjust_lr_fn", cfg.muon_adjust_lr_fn, ADJUST_LR_FNS)
    muon, adamw = split_parameters(model)
    decay = [p for p in adamw.values() if p.ndim >= 2]
    no_decay = [p for p in adamw.values() if p.ndim < 2]
    opt_muon = torch.optim.Muon(
        list(muon.values()),
        lr=cfg.lr,
        weight_decay=cfg.weight_decay,
        momentum=cfg.muon_momentum,
        nesterov=True,
        adjust_lr_fn=cfg.muon_adjust_lr_fn,
    )
    opt_adamw = torch.optim.AdamW(
        [{"params": decay, "weight_decay": cfg.weight_decay}, {"params": no_decay, "weight_decay": 0.0}],
        lr=cfg.lr,
        betas=cfg.adam_betas,
        eps=cfg.adam_eps,
    )
    return [opt_muon, opt_adamw]
