"""A small convolutional image encoder trained with the policy (`VisionConfig(provider="conv")`).

The stand-in for DINOv3 where its weights cannot be had: it learns from the policy's own loss, so its
features are fitted to the task instead of pre-trained. It returns patch tokens in the form every other
encoder gives (`(N, P, E)`, row-major over the patch grid), so pooling, the Perceiver-IO re-attention
and the inference engine take it unchanged.

Architecture (the experiment configuration: 168 x 224 frames, `patch_size` 28, `conv_channels` (16,),
`conv_strides` (4,), `embed_dim` 64):

    (N, 3, 168, 224) normalised pixels
    -> per (c, s) in zip(conv_channels, conv_strides): conv k x k stride s -> GroupNorm -> ReLU, with
       k = s + 1 (s even) or s + 2 (s odd) and padding (k - s + 1) // 2, so neighbouring windows
       overlap and the output is the input divided by s:           (N, 16, 42, 56)
    -> "patchify": conv r x r stride r, r = patch_size / prod(conv_strides) = 7 -> GroupNorm -> ReLU
                                                                     (N, 64, 6, 8)
    -> conv 3 x 3 stride 1 on the patch grid (context from the neighbouring patches) -> GroupNorm -> ReLU
    -> 1 x 1 conv (a per-patch linear map, no activation) -> (N, 48, 64) patch tokens, row-major

Why so shallow at full resolution: on the CPU the layers at high resolution cost the time (memory
traffic of their activations and their backward), not the parameters. Measured on the shared 2-core
box (one thread, 192 frames = one batch of 8 windows, forward + backward): two stride-2 3x3 layers of
16 and 32 channels before the patchify took 5.7 s, one stride-4 layer of 16 channels 0.65 s.

GroupNorm (not BatchNorm): the statistics are per sample, so training and inference compute the same
function and batch 1 on the robot is no different from batch 64 in training. The first layers have no
bias (the GroupNorm after them has one).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch
from torch import nn

from spd_policy._vision import IMAGENET_MEAN, IMAGENET_STD, DinoVisionTransformer

if TYPE_CHECKING:
    from spd_policy._vision import VisionConfig


def group_count(channels: int, max_groups: int) -> int:
    """Groups of a GroupNorm over `channels`: the largest divisor of `channels` that is <= `max_groups`."""
    return max(g for g in range(1, min(channels, max_groups) + 1) if channels % g == 0)


class ConvEncoder(nn.Module):
    """Trainable CNN returning (N, P, E) patch tokens over the `cfg.grid_hw` grid; see the module docstring."""

    trainable = True
    """Marks an encoder trained with the policy (the optimiser, EMA and checkpoints carry its weights)."""

    def __init__(self, cfg: VisionConfig) -> None:
        super().__init__()
        self.cfg = cfg
        layers: list[nn.Module] = []
        c_in, e = 3, cfg.embed_dim
        r = cfg.patch_size // math.prod(cfg.conv_strides)
        kernels = [st + 1 + st % 2 for st in cfg.conv_strides] + [r, 3]
        strides = [*cfg.conv_strides, r, 1]
        for c, k, st in zip((*cfg.conv_channels, e, e), kernels, strides, strict=True):
            pad = 0 if k == st else (k - st + 1) // 2  # the patchify conv does not overlap
            layers += [
                nn.Conv2d(c_in, c, kernel_size=k, stride=st, padding=pad, bias=False),
                nn.GroupNorm(group_count(c, cfg.conv_groups), c),
                nn.ReLU(),
            ]
            c_in = c
        self.stem = nn.Sequential(*layers)
        self.proj = nn.Conv2d(e, e, kernel_size=1)
        self.register_buffer("pixel_mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
        nn.init.normal_(self.proj.weight, std=1.0 / math.sqrt(e))  # features of unit scale, no ReLU after

    preprocess = DinoVisionTransformer.preprocess  # centre crop to cfg.crop_hw, ImageNet normalisation

    def flops_per_frame(self) -> float:
        """Multiply-add FLOPs (2 per multiply-add) of the convolutions of one frame's forward."""
        h, w = self.cfg.crop_hw
        flops = 0.0
        for conv in [m for m in self.modules() if isinstance(m, nn.Conv2d)]:
            (k, _), (st, _), (pad, _) = conv.kernel_size, conv.stride, conv.padding
            h, w = (h + 2 * pad - k) // st + 1, (w + 2 * pad - k) // st + 1
            flops += 2.0 * h * w * conv.out_channels * conv.in_channels * k * k
        return flops

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        """(N, 3, h, w) normalised pixels -> (N, P, E) patch tokens, P = (h // p) * (w // p), row-major."""
        x = self.proj(self.stem(pixels))  # (N, E, h // p, w // p)
        return x.flatten(2).transpose(1, 2)
