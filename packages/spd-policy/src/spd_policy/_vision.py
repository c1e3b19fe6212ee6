"""Frozen DINOv3 ViT encoder (ViT-B/16 by default) and loading of its published weights; the choice of
image encoder (`VisionConfig.provider`: the frozen DINOv3 providers, or the trainable "conv" encoder of
`spd_policy._conv_encoder`).

The module tree follows facebookresearch/dinov3's `DinoVisionTransformer`, so its state-dict keys load
as they are: `cls_token`, `storage_tokens` (the 4 registers), `mask_token`, `patch_embed.proj`,
`rope_embed.periods`, `blocks.{i}.{norm1, attn.qkv, attn.proj, ls1.gamma, norm2, mlp.fc1, mlp.fc2,
ls2.gamma}`, `norm`. Checkpoints in timm's naming (`reg_token`, `gamma_1`, `attn.q_bias`/`v_bias`) and
in Hugging Face transformers' naming (`embeddings.*`, `layer.{i}.attention.{q,k,v,o}_proj`,
`layer_scale1.lambda1`, `mlp.up_proj`) are mapped onto it by :func:`load_dinov3_weights`.

Architecture (DINOv3 ViT-B/16): patch 16, width 768, 12 blocks of 12 heads, MLP x4 (GELU), LayerScale,
one class token + 4 register tokens, no learned position table: 2-D RoPE on patch tokens with base 100
and coordinates normalised to [-1, 1] per axis; the key bias of the fused qkv projection is zero.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from spd_policy._errors import InvalidConfigError, MissingExtraError, UnknownChoiceError, WeightLoadingError

PROVIDERS = ("native", "timm", "transformers", "conv")
FROZEN_PROVIDERS = ("native", "timm", "transformers")
"""The DINOv3 providers: frozen, weights from `checkpoint_path` (or a hub name); "conv" is trained."""
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclasses.dataclass
class VisionConfig:
    """The image encoder; defaults are the frozen DINOv3 ViT-B/16 (86M parameters).

    provider "conv" is the small CNN of `spd_policy._conv_encoder`, trained with the policy: it reads
    `patch_size` (total stride: one token per p x p pixels), `embed_dim` (token width E), `crop_hw`,
    `conv_channels` and `conv_groups`; the ViT fields (depth, heads, registers, RoPE) do not apply to it.
    """

    patch_size: int = 16
    embed_dim: int = 768
    depth: int = 12
    n_heads: int = 12
    mlp_ratio: float = 4.0
    n_registers: int = 4  # DINOv3's "storage tokens"
    rope_base: float = 100.0
    layer_norm_eps: float = 1e-5
    layerscale_init: float = 1e-5
    # 168 px is not a multiple of 16: the frame is centre-cropped to 160 x 224 -> 10 x 14 = 140 patches.
    crop_hw: tuple[int, int] = (160, 224)
    checkpoint_path: str | None = None  # local .safetensors / .pth; None = random init (tests)
    # "native": this file, weights from checkpoint_path; "timm": timm.create_model(timm_name);
    # "transformers": this file, weights from transformers' AutoModel.from_pretrained(checkpoint_path or hf_name)
    provider: str = "native"
    timm_name: str = "vit_base_patch16_dinov3.lvd1689m"
    hf_name: str = "facebook/dinov3-vitb16-pretrain-lvd1689m"
    # provider "conv" (spd_policy._conv_encoder): one conv (GroupNorm, ReLU) per (channels, stride) entry,
    # then a patchify conv of stride patch_size / prod(conv_strides) to embed_dim, a 3x3 conv on the patch
    # grid and a 1x1 projection; GroupNorm groups: the largest divisor of the width <= conv_groups
    conv_channels: tuple[int, ...] = (16,)
    conv_strides: tuple[int, ...] = (4,)
    conv_groups: int = 8

    def __post_init__(self) -> None:
        if self.provider not in PROVIDERS:
            raise UnknownChoiceError("vision provider", self.provider, PROVIDERS)
        self.crop_hw = tuple(self.crop_hw)
        self.conv_channels = tuple(self.conv_channels)
        self.conv_strides = tuple(self.conv_strides)
        if self.provider != "conv":
            return
        if len(self.conv_channels) != len(self.conv_strides) or min(self.conv_strides, default=1) < 1:
            raise InvalidConfigError(
                f"conv encoder: conv_channels={self.conv_channels} and conv_strides={self.conv_strides} "
                "need one stride >= 1 per channel count"
            )
        if self.checkpoint_path is not None:
            raise InvalidConfigError(
                f"VisionConfig(provider='conv') is trained with the policy and takes no checkpoint_path "
                f"(got {self.checkpoint_path!r}): its weights are in the policy's checkpoints; "
                f"pre-trained DINOv3 weights go with provider one of {FROZEN_PROVIDERS}"
            )
        down = math.prod(self.conv_strides)
        if self.patch_size % down:
            raise InvalidConfigError(
                f"conv encoder: patch_size={self.patch_size} must be a multiple of prod(conv_strides)="
                f"{down} (the strided convs downsample by that, the patchify conv does the rest)"
            )
        if any(n % self.patch_size for n in self.crop_hw):
            raise InvalidConfigError(
                f"conv encoder: crop_hw={self.crop_hw} must be multiples of patch_size={self.patch_size}"
            )

    @property
    def trainable(self) -> bool:
        """Whether the encoder is trained with the policy (provider "conv") rather than frozen."""
        return self.provider == "conv"

    @property
    def grid_hw(self) -> tuple[int, int]:
        return (self.crop_hw[0] // self.patch_size, self.crop_hw[1] // self.patch_size)

    @property
    def n_patches(self) -> int:
        h, w = self.grid_hw
        return h * w


class RopePositionEmbedding(nn.Module):
    """DINOv3's 2-D axial RoPE: periods base^(2i / (Dh/2)), coordinates in [-1, 1] per axis."""

    def __init__(self, head_dim: int, base: float) -> None:
        super().__init__()
        self.head_dim = head_dim
        periods = base ** (2 * torch.arange(head_dim // 4, dtype=torch.float32) / (head_dim // 2))
        self.register_buffer("periods", periods, persistent=True)

    def forward(self, H: int, W: int) -> tuple[torch.Tensor, torch.Tensor]:
        dev = self.periods.device
        coords_h = torch.arange(0.5, H, device=dev, dtype=torch.float32) / H
        coords_w = torch.arange(0.5, W, device=dev, dtype=torch.float32) / W
        coords = torch.stack(torch.meshgrid(coords_h, coords_w, indexing="ij"), dim=-1).flatten(0, 1)
        coords = 2.0 * coords - 1.0  # (HW, 2) in [-1, 1]
        angles = 2 * math.pi * coords[:, :, None] / self.periods[None, None, :]  # (HW, 2, Dh/4)
        angles = angles.flatten(1, 2).tile(2)  # (HW, Dh)
        return torch.sin(angles), torch.cos(angles)


def _rotate_half(x: torch.Tensor) -> torch.Tensor:
    x1, x2 = x.chunk(2, dim=-1)
    return torch.cat((-x2, x1), dim=-1)


class SelfAttention(nn.Module):
    def __init__(self, dim: int, n_heads: int) -> None:
        super().__init__()
        self.n_heads = n_heads
        self.qkv = nn.Linear(dim, 3 * dim, bias=True)
        self.proj = nn.Linear(dim, dim, bias=True)

    def forward(self, x: torch.Tensor, rope: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        """x (B, N, C); rope = (sin, cos) of shape (N, hs) over all N tokens (prefix rows sin 0, cos 1)."""
        B, N, C = x.shape
        qkv = self.qkv(x).view(B, N, 3, self.n_heads, C // self.n_heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv.unbind(0)  # each (B, nh, N, hs)
        sin, cos = (r.to(q.dtype) for r in rope)  # (N, hs)
        q = q * cos + _rotate_half(q) * sin  # exact identity on the prefix rows
        k = k * cos + _rotate_half(k) * sin
        y = F.scaled_dot_product_attention(q, k, v)  # (B, nh, N, hs)
        return self.proj(y.transpose(1, 2).reshape(B, N, C))


class LayerScale(nn.Module):
    def __init__(self, dim: int, init: float) -> None:
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), init))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.gamma


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(F.gelu(self.fc1(x)))


class SelfAttentionBlock(nn.Module):
    def __init__(self, cfg: VisionConfig) -> None:
        super().__init__()
        d = cfg.embed_dim
        self.norm1 = nn.LayerNorm(d, eps=cfg.layer_norm_eps)
        self.attn = SelfAttention(d, cfg.n_heads)
        self.ls1 = LayerScale(d, cfg.layerscale_init)
        self.norm2 = nn.LayerNorm(d, eps=cfg.layer_norm_eps)
        self.mlp = Mlp(d, int(d * cfg.mlp_ratio))
        self.ls2 = LayerScale(d, cfg.layerscale_init)

    def forward(self, x: torch.Tensor, rope: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        x = x + self.ls1(self.attn(self.norm1(x), rope))
        return x + self.ls2(self.mlp(self.norm2(x)))


class PatchEmbed(nn.Module):
    """Non-overlapping p x p patches -> D features: the stride-p convolution `proj` (its weights, its
    checkpoint names), computed as one matrix product over the unfolded patches (same sums, and no
    convolution-algorithm search on the GPU)."""

    def __init__(self, patch_size: int, dim: int) -> None:
        super().__init__()
        self.patch_size = patch_size
        self.proj = nn.Conv2d(3, dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) -> (B, h * w, D), h = H // p, w = W // p (like the convolution, a remainder is dropped)."""
        B, C, H, W = x.shape
        p = self.patch_size
        h, w = H // p, W // p
        x = x[..., : h * p, : w * p].reshape(B, C, h, p, w, p).permute(0, 2, 4, 1, 3, 5)
        weight = self.proj.weight.reshape(self.proj.out_channels, C * p * p)  # (D, C, p, p) -> (D, C p p)
        return F.linear(x.reshape(B, h * w, C * p * p), weight, self.proj.bias)


class DinoVisionTransformer(nn.Module):
    """DINOv3 ViT returning normalised patch tokens; see the module docstring."""

    def __init__(self, cfg: VisionConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d = cfg.embed_dim
        self.patch_embed = PatchEmbed(cfg.patch_size, d)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, d))
        self.storage_tokens = nn.Parameter(torch.zeros(1, cfg.n_registers, d))
        self.mask_token = nn.Parameter(torch.zeros(1, d))  # unused at inference; kept so checkpoints load
        self.rope_embed = RopePositionEmbedding(d // cfg.n_heads, cfg.rope_base)
        self.blocks = nn.ModuleList([SelfAttentionBlock(cfg) for _ in range(cfg.depth)])
        self.norm = nn.LayerNorm(d, eps=cfg.layer_norm_eps)
        self.register_buffer("pixel_mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        nn.init.normal_(self.cls_token, std=0.02)
        nn.init.normal_(self.storage_tokens, std=0.02)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.trunc_normal_(m.weight, std=0.02)
                nn.init.zeros_(m.bias)

    def preprocess(self, images_u8: torch.Tensor, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """(N, 3, H, W) uint8 RGB -> centre-cropped, ImageNet-normalised (N, 3, h, w) in `dtype`.

        (x / 255 - mean) / std as one multiply-add in float32, then one cast to `dtype` (bf16 under
        autocast: the value the first matrix product would have cast to anyway).
        """
        h, w = self.cfg.crop_hw
        H, W = images_u8.shape[-2:]
        top, left = (H - h) // 2, (W - w) // 2
        x = images_u8[..., top : top + h, left : left + w].float()
        x = torch.addcmul(-self.pixel_mean / self.pixel_std, x, 1.0 / (255.0 * self.pixel_std))
        return x.to(dtype)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        """(N, 3, h, w) normalised pixels -> (N, P, D) normalised patch tokens (registers and class dropped)."""
        N, _, h, w = pixels.shape
        p = self.cfg.patch_size
        x = self.patch_embed(pixels)  # (N, P, D)
        prefix = torch.cat((self.cls_token, self.storage_tokens), dim=1).expand(N, -1, -1).to(x.dtype)
        x = torch.cat((prefix, x), dim=1)
        n_prefix = prefix.shape[1]
        sin, cos = self.rope_embed(h // p, w // p)  # (HW, hs); the prefix tokens get no rotation
        rope = (F.pad(sin, (0, 0, n_prefix, 0), value=0.0), F.pad(cos, (0, 0, n_prefix, 0), value=1.0))
        for blk in self.blocks:
            x = blk(x, rope)
        return self.norm(x)[:, n_prefix:]


class TimmEncoder(nn.Module):
    """The same interface over `timm.create_model(...)` (optional extra `spd-policy[timm]`)."""

    def __init__(self, cfg: VisionConfig) -> None:
        super().__init__()
        try:
            import timm
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise MissingExtraError(
                "timm",
                "timm",
                "VisionConfig(provider='timm') (or use provider='native' with a local checkpoint_path)",
            ) from e
        kwargs = {"pretrained": cfg.checkpoint_path is None, "num_classes": 0, "dynamic_img_size": True}
        if cfg.checkpoint_path is not None:
            kwargs["pretrained"] = True
            kwargs["pretrained_cfg_overlay"] = {"file": cfg.checkpoint_path}
        self.cfg = cfg
        self.model = timm.create_model(cfg.timm_name, **kwargs)
        self.register_buffer("pixel_mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    preprocess = DinoVisionTransformer.preprocess

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        x = self.model.forward_features(pixels)
        return x[:, self.model.num_prefix_tokens :]


def build_encoder(cfg: VisionConfig) -> nn.Module:
    """Build the encoder named by `cfg.provider`: a DINOv3 provider frozen (no gradients, eval mode), weights
    from `cfg.checkpoint_path` if given; "conv" trainable, freshly initialised (its weights come with the
    policy's checkpoints)."""
    if cfg.provider == "conv":
        from spd_policy._conv_encoder import ConvEncoder

        return ConvEncoder(cfg)
    if cfg.provider == "native":
        enc = DinoVisionTransformer(cfg)
        if cfg.checkpoint_path is not None:
            load_dinov3_weights(enc, cfg.checkpoint_path)
    elif cfg.provider == "timm":
        enc = TimmEncoder(cfg)
    elif cfg.provider == "transformers":
        try:
            from transformers import AutoModel
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError(
                "VisionConfig(provider='transformers') needs the transformers package (`pip install transformers`)"
                " or use provider='native' with a local checkpoint_path"
            ) from e
        hf = AutoModel.from_pretrained(cfg.checkpoint_path or cfg.hf_name)
        enc = DinoVisionTransformer(cfg)
        _load_converted(enc, hf.state_dict(), cfg.checkpoint_path or cfg.hf_name)
    else:
        raise UnknownChoiceError("vision provider", cfg.provider, PROVIDERS)
    for p in enc.parameters():
        p.requires_grad_(False)
    return enc.eval()


def _read_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    path = Path(path)
    if not path.exists():
        raise WeightLoadingError(f"encoder checkpoint {path} does not exist")
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        return load_file(str(path))
    sd = torch.load(str(path), map_location="cpu", weights_only=True)
    for key in ("model", "state_dict", "teacher"):
        if isinstance(sd, dict) and key in sd and isinstance(sd[key], dict):
            sd = sd[key]
    return sd


def convert_dinov3_state_dict(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Map a DINOv3 state dict in Meta's, timm's or Hugging Face's naming onto this module's names."""
    sd = dict(sd)
    for prefix in ("model.", "module.", "backbone.", "encoder."):
        if sd and all(k.startswith(prefix) for k in sd):
            sd = {k[len(prefix) :]: v for k, v in sd.items()}
    out: dict[str, torch.Tensor] = {}
    if any(k.startswith("embeddings.") for k in sd):  # Hugging Face transformers DINOv3ViTModel
        hf = {
            "embeddings.cls_token": "cls_token",
            "embeddings.register_tokens": "storage_tokens",
            "embeddings.mask_token": "mask_token",
            "embeddings.patch_embeddings.weight": "patch_embed.proj.weight",
            "embeddings.patch_embeddings.bias": "patch_embed.proj.bias",
            "norm.weight": "norm.weight",
            "norm.bias": "norm.bias",
        }
        layers: dict[int, dict[str, torch.Tensor]] = {}
        for k, v in sd.items():
            if k in hf:
                out[hf[k]] = v.reshape(1, -1) if k == "embeddings.mask_token" else v
            elif k.startswith("layer."):
                i, rest = k[len("layer.") :].split(".", 1)
                layers.setdefault(int(i), {})[rest] = v
        for i, lay in layers.items():
            b = f"blocks.{i}."
            out[b + "attn.qkv.weight"] = torch.cat(
                [lay[f"attention.{n}_proj.weight"] for n in ("q", "k", "v")], dim=0
            )
            qb = lay["attention.q_proj.bias"]
            out[b + "attn.qkv.bias"] = torch.cat([qb, torch.zeros_like(qb), lay["attention.v_proj.bias"]])
            ren = {
                "attention.o_proj": "attn.proj",
                "norm1": "norm1",
                "norm2": "norm2",
                "mlp.up_proj": "mlp.fc1",
                "mlp.down_proj": "mlp.fc2",
            }
            for src, dst in ren.items():
                for s in ("weight", "bias"):
                    if f"{src}.{s}" in lay:
                        out[f"{b}{dst}.{s}"] = lay[f"{src}.{s}"]
            out[b + "ls1.gamma"] = lay["layer_scale1.lambda1"]
            out[b + "ls2.gamma"] = lay["layer_scale2.lambda1"]
        return out
    for k, v in sd.items():
        if k.endswith("attn.qkv.bias_mask") or k.startswith("head.") or k.startswith("local_cls_norm"):
            continue
        if k.endswith("attn.q_bias"):  # timm splits the qkv bias; k's part is fixed at zero
            v_bias = sd[k.replace("q_bias", "v_bias")]
            out[k.replace("q_bias", "qkv.bias")] = torch.cat([v, torch.zeros_like(v), v_bias])
            continue
        if k.endswith("attn.v_bias"):
            continue
        k = (
            k.replace("reg_token", "storage_tokens")
            .replace("gamma_1", "ls1.gamma")
            .replace("gamma_2", "ls2.gamma")
        )
        if k.endswith("attn.qkv.bias") and k.replace("bias", "bias_mask") in sd:
            mask = sd[k.replace("bias", "bias_mask")]
            v = torch.where(torch.isnan(mask), v, v * mask)
        if k == "mask_token" and v.ndim == 3:
            v = v.reshape(1, -1)
        out[k] = v
    return out


def load_dinov3_weights(encoder: DinoVisionTransformer, path: str | Path) -> None:
    """Load a local DINOv3 checkpoint (.safetensors or .pth; Meta, timm or HF naming) into `encoder`."""
    _load_converted(encoder, _read_state_dict(path), path)


def _load_converted(encoder: DinoVisionTransformer, raw: dict[str, torch.Tensor], path: object) -> None:
    sd = convert_dinov3_state_dict(raw)
    own = encoder.state_dict()
    sd.setdefault("rope_embed.periods", own["rope_embed.periods"])  # timm/HF recompute it
    missing = sorted(set(own) - set(sd))
    unexpected = sorted(set(sd) - set(own))
    if missing or unexpected:
        raise WeightLoadingError(
            f"checkpoint {path} does not match the DINOv3 encoder: missing {missing[:10]}, "
            f"unexpected {unexpected[:10]}"
        )
    bad = [k for k in own if tuple(own[k].shape) != tuple(sd[k].shape)]
    if bad:
        raise WeightLoadingError(
            f"checkpoint {path} has wrong shapes for {bad[:5]}: "
            + ", ".join(f"{k}: {tuple(sd[k].shape)} vs {tuple(own[k].shape)}" for k in bad[:5])
        )
    encoder.load_state_dict({k: v.to(own[k].dtype) for k, v in sd.items()})
