"""GPU augmentations applied to a loaded batch (torch; any device). Need the `torch` extra.

All take and return the loader's batch mapping (see `loader`), never modify their input in place, and draw
randomness from a `torch.Generator` so that a seed reproduces them.

* `tint_instances`: multiply the RGB of each object instance (mask kind "object") by a random colour.
* `swap_background`: replace background pixels (no geom) by a random procedural texture, and table/static
  pixels by a texture modulated by their original brightness (keeps shading and shadows).
* `mirror_batch`: the symmetry augmentation. Reflect the world through the robot's x-z plane: joint
  vectors go through `spd_sim.joints.mirror_joints` (`MIRROR_PERM`, `MIRROR_SIGN`; arms swap sides), every
  image is flipped left-right, and the two wrist cameras swap. In normalised space the same map applies
  when the normalisation stats are symmetric (`NormStats.symmetrized`, the loader's default). The top
  camera sits on the symmetry plane, so its flipped image is the mirrored view; the wrist cameras are
  mounted mirror-symmetrically on mirror-image hands, so left flipped = mirrored right.
  Mirroring twice is the identity (tests/test_augment.py).
* `augment_batch`: the training-time entry (spd-policy's trainer calls it through `PolicyBatches.augment`
  on the training device): each sample independently gets each augmentation with its own probability, in
  the order tint -> background -> mirror, and the counts of samples that got each one come back as device
  tensors (no host synchronisation). Samples without instance masks (`has_masks` False: real-robot
  episodes) get only the mirror: tint and background need to know which pixel is what.

Every function runs on the device of the batch's tensors with no copy to the host, in the current CUDA
stream (the training step's), so the augmentation is one more set of kernels ahead of the forward pass.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

from spd_data._errors import MissingDependencyError

try:
    import torch
except ModuleNotFoundError as e:  # the `torch` extra
    raise MissingDependencyError("torch", "torch", "spd-data's batch augmentations") from e

from spd_sim import CAMERA_NAMES
from spd_sim.joints import MIRROR_PERM, MIRROR_SIGN

KIND_CODES: dict[str, int] = {"background": 0, "static": 1, "robot": 2, "object": 3}
"""Instance kind -> code in `instance_kinds`."""

AUGMENTATIONS = ("tint", "background", "mirror")
"""The training augmentations, in the order `augment_batch` applies them (names of its probabilities)."""

JOINT_KEYS = ("proprio", "prev_action", "actions")
CAMERA_SWAP = [
    CAMERA_NAMES.index(n.replace("left", "@").replace("right", "left").replace("@", "right"))
    for n in CAMERA_NAMES
]
"""Camera k of the mirrored batch comes from camera CAMERA_SWAP[k] (top stays, wrists swap)."""


def _pixel_kinds(batch: dict[str, Any]) -> torch.Tensor:
    """(B, S, K, H, W) kind code of every pixel, through the per-sample instance kind table."""
    masks = batch["masks"].long()
    kinds = batch["instance_kinds"].to(masks.device).long()  # (B, I)
    b = masks.shape[0]
    return torch.gather(kinds, 1, masks.reshape(b, -1).clamp_(0, kinds.shape[1] - 1)).reshape(masks.shape)


def tint_instances(
    batch: dict[str, Any],
    generator: torch.Generator | None = None,
    *,
    strength: float = 0.5,
    which: torch.Tensor | None = None,
) -> dict[str, Any]:
    """Random per-(sample, instance) RGB gain in [1 - strength, 1 + strength] on object pixels (of the
    samples where the (B,) bool `which` is True; all samples when None)."""
    images, masks = batch["images"], batch["masks"].long()
    b, n_inst = masks.shape[0], batch["instance_kinds"].shape[1]
    dev = images.device
    gains = 1.0 + strength * (2 * torch.rand((b, n_inst, 3), generator=generator, device=dev) - 1)
    kinds = batch["instance_kinds"].to(dev)
    keep = kinds != KIND_CODES["object"]
    if which is not None:
        keep = keep | ~which.to(dev).view(b, 1)
    gains = torch.where(keep[..., None], torch.ones_like(gains), gains)
    flat = masks.reshape(b, -1).clamp(0, n_inst - 1)  # (B, P)
    g = torch.gather(gains, 1, flat[..., None].expand(-1, -1, 3))  # (B, P, 3)
    g = g.reshape(*masks.shape, 3).movedim(-1, -3)  # (B, S, K, 3, H, W)
    out = dict(batch)
    out["images"] = (images.float() * g).clamp_(0, 255).round_().to(torch.uint8)
    return out


def _textures(shape: tuple[int, ...], generator: torch.Generator | None, device) -> torch.Tensor:
    """(B, 3, H, W) float textures in [0, 255]: random base colour + checker/stripes of random scale."""
    b, h, w = shape
    base = torch.rand((b, 3, 1, 1), generator=generator, device=device) * 255
    alt = torch.rand((b, 3, 1, 1), generator=generator, device=device) * 255
    period = 4 + (torch.rand((b, 1, 1, 1), generator=generator, device=device) * 28)
    yy = torch.arange(h, device=device).view(1, 1, h, 1)
    xx = torch.arange(w, device=device).view(1, 1, 1, w)
    checker = (((yy / period).floor() + (xx / period).floor()) % 2).float()
    return base * (1 - checker) + alt * checker


def swap_background(
    batch: dict[str, Any],
    generator: torch.Generator | None = None,
    *,
    table: bool = True,
    which: torch.Tensor | None = None,
) -> dict[str, Any]:
    """Background pixels get a random texture per (sample, camera); with `table`, static pixels get another
    texture scaled by their original brightness / mean brightness (shading kept). Only the samples where
    the (B,) bool `which` is True change (all when None)."""
    images = batch["images"]
    b, _s, k, _, h, w = images.shape
    dev = images.device
    kinds = _pixel_kinds(batch)[:, :, :, None]  # (B, S, K, 1, H, W)
    if which is not None:  # samples left alone: every pixel reads as "robot" (never swapped)
        kinds = torch.where(which.to(dev).view(b, 1, 1, 1, 1, 1), kinds, KIND_CODES["robot"])
    img = images.float()
    bg = _textures((b * k, h, w), generator, dev).reshape(b, 1, k, 3, h, w)
    out_img = torch.where(kinds == KIND_CODES["background"], bg.expand_as(img), img)
    if table:
        tex = _textures((b * k, h, w), generator, dev).reshape(b, 1, k, 3, h, w)
        lum = img.mean(dim=3, keepdim=True)
        static = kinds == KIND_CODES["static"]
        mean_lum = (lum * static).sum(dim=(-1, -2), keepdim=True) / static.sum(
            dim=(-1, -2), keepdim=True
        ).clamp(min=1)
        shaded = tex * (lum / mean_lum.clamp(min=1.0))
        out_img = torch.where(static, shaded, out_img)
    out = dict(batch)
    out["images"] = out_img.clamp_(0, 255).round_().to(torch.uint8)
    return out


@functools.cache
def _device_constants(device: torch.device, dtype: torch.dtype) -> tuple[torch.Tensor, ...]:
    """MIRROR_PERM, MIRROR_SIGN and CAMERA_SWAP as tensors on `device`, copied there once per process."""
    return (
        torch.tensor(MIRROR_PERM, device=device),
        torch.tensor(MIRROR_SIGN, device=device, dtype=dtype),
        torch.tensor(CAMERA_SWAP, device=device),
    )


def mirror_joint_tensor(x: torch.Tensor) -> torch.Tensor:
    """(..., 56) -> mirrored (..., 56): `x[..., MIRROR_PERM] * MIRROR_SIGN` (torch twin of mirror_joints)."""
    perm, sign, _ = _device_constants(x.device, x.dtype)
    return x.index_select(-1, perm) * sign


def mirror_batch(batch: dict[str, Any], which: torch.Tensor | None = None) -> dict[str, Any]:
    """Mirror every sample (or those where the (B,) bool `which` is True): joints, images, masks, cameras."""
    out = dict(batch)
    b = batch["proprio"].shape[0]
    if which is None:
        which = torch.ones(b, dtype=torch.bool, device=batch["proprio"].device)
    which = which.to(batch["proprio"].device)
    for key in JOINT_KEYS:
        x = batch[key]
        out[key] = torch.where(which.view(b, *([1] * (x.dim() - 1))), mirror_joint_tensor(x), x)
    for key, cam_dim in (("images", 2), ("masks", 2)):
        if key in batch:
            x = batch[key]
            swap = _device_constants(x.device, torch.float32)[2]
            w = which.to(x.device).view(b, *([1] * (x.dim() - 1)))
            m = x.index_select(cam_dim, swap).flip(-1)
            out[key] = torch.where(w, m, x)
    return out


def random_mirror(
    batch: dict[str, Any], generator: torch.Generator | None = None, p: float = 0.5
) -> dict[str, Any]:
    """Mirror each sample with probability p."""
    b = batch["proprio"].shape[0]
    which = torch.rand(b, generator=generator, device=batch["proprio"].device) < p
    return mirror_batch(batch, which)


def augment_batch(
    batch: dict[str, Any],
    generator: torch.Generator | None,
    probabilities: Mapping[str, float],
    *,
    tint_strength: float = 0.5,
) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """The training augmentations on one batch: returns (augmented batch, counts).

    `probabilities`: {"tint": p, "background": p, "mirror": p} (names in `AUGMENTATIONS`, each in
    [0, 1]); a missing name means 0. Each sample draws each augmentation independently. The batch needs
    `images`, `masks` and `instance_kinds` when tint or background may apply; `has_masks` (B,) bool, if
    present, restricts those two to the samples with masks. `counts[name]` is a () int64 tensor on the
    batch's device: how many samples got that augmentation (read it when you log, not every step).

    The same pixels as `tint_instances` then `swap_background` then `mirror_batch`, fused so that the images
    are converted once (float16 on CUDA, float32 on the CPU), the per-pixel instance lookup is shared, and
    the result is rounded to uint8 once; the mirror then moves uint8 pixels only.
    """
    unknown = sorted(set(probabilities) - set(AUGMENTATIONS))
    if unknown:
        raise ValueError(f"unknown augmentation(s) {unknown}; valid: {list(AUGMENTATIONS)}")
    for name, p in probabilities.items():
        if not 0.0 <= float(p) <= 1.0:
            raise ValueError(f"augmentation probability {name}={p} is not in [0, 1]")
    dev = batch["proprio"].device
    b = batch["proprio"].shape[0]
    p_tint, p_bg, p_mirror = (float(probabilities.get(n, 0.0)) for n in AUGMENTATIONS)
    draws = torch.rand((3, b), generator=generator, device=dev)
    zero = torch.zeros((), dtype=torch.int64, device=dev)
    has_masks = batch.get("has_masks")
    pixel_ok = torch.ones(b, dtype=torch.bool, device=dev) if has_masks is None else has_masks.to(dev).bool()
    which_tint = (draws[0] < p_tint) & pixel_ok
    which_bg = (draws[1] < p_bg) & pixel_ok
    which_mirror = draws[2] < p_mirror
    out = dict(batch)
    if p_tint > 0 or p_bg > 0:
        out["images"] = _tint_and_background(
            batch,
            generator,
            which_tint if p_tint > 0 else None,
            which_bg if p_bg > 0 else None,
            tint_strength,
        )
    if p_mirror > 0:
        out = mirror_batch(out, which_mirror)
    counts = {
        "tint": which_tint.sum() if p_tint > 0 else zero,
        "background": which_bg.sum() if p_bg > 0 else zero,
        "mirror": which_mirror.sum() if p_mirror > 0 else zero,
    }
    return out, counts


def _tint_and_background(
    batch: dict[str, Any],
    generator: torch.Generator | None,
    which_tint: torch.Tensor | None,
    which_bg: torch.Tensor | None,
    strength: float,
) -> torch.Tensor:
    """(B, S, K, 3, H, W) uint8: object tint on the `which_tint` samples, then background/table textures on
    the `which_bg` samples (each a (B,) bool or None for none), in one float pass."""
    images = batch["images"]
    b, _s, k, _, h, w = images.shape
    dev = images.device
    wdt = torch.float16 if dev.type == "cuda" else torch.float32
    kinds_table = batch["instance_kinds"].to(dev)
    n_inst = kinds_table.shape[1]
    flat = batch["masks"].reshape(b, -1).long().clamp_(0, n_inst - 1)
    flat += (torch.arange(b, device=dev) * n_inst)[:, None]  # (B, P) row of the (B * I) instance tables
    x = images.to(wdt)
    if which_tint is not None:
        gains = 1.0 + strength * (2 * torch.rand((b, n_inst, 3), generator=generator, device=dev) - 1)
        tinted = (kinds_table == KIND_CODES["object"]) & which_tint[:, None]
        gains = torch.where(tinted[..., None], gains, torch.ones_like(gains)).to(wdt).reshape(-1, 3)
        g = gains[flat].reshape(*batch["masks"].shape, 3).movedim(-1, -3)  # (B, S, K, 3, H, W)
        x = x * g
    if which_bg is not None:
        kinds = kinds_table.reshape(-1).long()[flat].reshape(batch["masks"].shape)[:, :, :, None]
        sel = which_bg.view(b, 1, 1, 1, 1, 1)
        bg = _textures((b * k, h, w), generator, dev).reshape(b, 1, k, 3, h, w).to(wdt)
        x = torch.where(sel & (kinds == KIND_CODES["background"]), bg, x)
        tex = _textures((b * k, h, w), generator, dev).reshape(b, 1, k, 3, h, w)
        static = sel & (kinds == KIND_CODES["static"])  # (B, S, K, 1, H, W)
        lum = x.mean(dim=3, keepdim=True, dtype=torch.float32)  # sums over H x W overflow float16
        mean_lum = (lum * static).sum(dim=(-1, -2), keepdim=True) / static.sum(
            dim=(-1, -2), keepdim=True
        ).clamp(min=1)
        shaded = (tex * (lum / mean_lum.clamp(min=1.0))).to(wdt)
        x = torch.where(static, shaded, x)
    return x.clamp_(0, 255).round_().to(torch.uint8)
