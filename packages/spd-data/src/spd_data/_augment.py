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
"""

from __future__ import annotations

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
    batch: dict[str, Any], generator: torch.Generator | None = None, *, strength: float = 0.5
) -> dict[str, Any]:
    """Random per-(sample, instance) RGB gain in [1 - strength, 1 + strength] on object pixels."""
    images, masks = batch["images"], batch["masks"].long()
    b, n_inst = masks.shape[0], batch["instance_kinds"].shape[1]
    dev = images.device
    gains = 1.0 + strength * (2 * torch.rand((b, n_inst, 3), generator=generator, device=dev) - 1)
    kinds = batch["instance_kinds"].to(dev)
    gains[kinds != KIND_CODES["object"]] = 1.0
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
    batch: dict[str, Any], generator: torch.Generator | None = None, *, table: bool = True
) -> dict[str, Any]:
    """Background pixels get a random texture per (sample, camera); with `table`, static pixels get another
    texture scaled by their original brightness / mean brightness (shading kept)."""
    images = batch["images"]
    b, _s, k, _, h, w = images.shape
    dev = images.device
    kinds = _pixel_kinds(batch)[:, :, :, None]  # (B, S, K, 1, H, W)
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


def mirror_joint_tensor(x: torch.Tensor) -> torch.Tensor:
    """(..., 56) -> mirrored (..., 56): `x[..., MIRROR_PERM] * MIRROR_SIGN` (torch twin of mirror_joints)."""
    perm = torch.tensor(MIRROR_PERM, device=x.device)
    sign = torch.tensor(MIRROR_SIGN, device=x.device, dtype=x.dtype)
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
    swap = torch.as_tensor(CAMERA_SWAP)
    for key, cam_dim in (("images", 2), ("masks", 2)):
        if key in batch:
            x = batch[key]
            w = which.to(x.device).view(b, *([1] * (x.dim() - 1)))
            m = x.index_select(cam_dim, swap.to(x.device)).flip(-1)
            out[key] = torch.where(w, m, x)
    return out


def random_mirror(
    batch: dict[str, Any], generator: torch.Generator | None = None, p: float = 0.5
) -> dict[str, Any]:
    """Mirror each sample with probability p."""
    b = batch["proprio"].shape[0]
    which = torch.rand(b, generator=generator, device=batch["proprio"].device) < p
    return mirror_batch(batch, which)
