"""The SPD policy: a causal flow-matching transformer over proprioception, actions and camera tokens.

Read top-down: config, rotary embedding on timestamps, the timestamp-defined sliding-window mask and
its two attention paths (FlexAttention / exact masked SDPA), the building blocks, and `Policy`.

Sequence (defaults): 256 timesteps at 30 Hz. Every timestep carries a proprioception token and a
previous-action token; every 8th timestep also carries 4 pooled tokens per camera (3 cameras) and an
action chunk of 8 noised action tokens. Observation tokens (proprio, previous action, image) use the
base trunk weights; chunk tokens use the action-expert weights (pi0); both streams meet in one attention.

Who attends to whom (the mask, defined on timestamps in units of steps, dt = t_query - t_key):
- any query -> observation key: 0 <= dt < window (32 steps), rounded to the step grid: causal, sliding.
- chunk query -> chunk key: only inside its own chunk (bidirectional).
- observation query -> chunk key: never. So observation tokens never see noised actions, the
  observation stream is exactly what the inference engine keeps in its rolling KV cache, and all 32
  chunks of a window can be denoised in parallel with independent t.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from functools import cache

import torch
import torch.nn.functional as F
from torch import nn

from spd_policy._batch import (
    CAMERA_NAMES,
    CONTROL_RATE_HZ,
    IMAGE_EVERY_STEPS,
    IMAGE_HW,
    JOINT_DIM,
    PolicyBatch,
)
from spd_policy._errors import InvalidConfigError, UnknownChoiceError
from spd_policy._vision import VisionConfig, build_encoder

ATTENTION_BACKENDS = ("auto", "flex", "sdpa")


@dataclasses.dataclass
class PolicyConfig:
    """Every number of the model. Defaults are the published configuration (222M parameters)."""

    # --- conventions shared with spd-data (see batch.py)
    action_dim: int = JOINT_DIM
    proprio_dim: int = JOINT_DIM
    camera_names: tuple[str, ...] = CAMERA_NAMES
    image_hw: tuple[int, int] = IMAGE_HW
    rate_hz: float = CONTROL_RATE_HZ
    seq_steps: int = 256  # timesteps per training window
    image_every_steps: int = IMAGE_EVERY_STEPS  # images and action chunks every 8th step
    # --- ablation switches
    chunk_size: int = 8  # actions per chunk token group, {8, 32}
    attn_window_steps: int = 32  # sliding window in timesteps, {1, 32}
    # --- vision
    vision: VisionConfig = dataclasses.field(default_factory=VisionConfig)
    n_pool_queries: int = 4  # pooled tokens per camera and frame
    xattn_every: int = 2  # Perceiver-IO re-attention to patches after every 2nd trunk block (not the last)
    # --- trunk (the action expert mirrors it with its own weights)
    n_layer: int = 8
    d_model: int = 768
    n_head: int = 12
    mlp_ratio: int = 4
    rope_base: float = 10_000.0  # temporal RoPE; positions are timestamps in steps
    norm_eps: float = 1e-5
    # --- flow head
    fourier_dim: int = 256  # Gaussian Fourier features of t (sin and cos halves)
    fourier_sigma: float = 4.0  # std of the Fourier frequencies; t in [0, 1] so a few cycles suffice
    chunk_pos_dim: int = 256  # sinusoidal embedding of the position inside the chunk
    n_euler_steps: int = 10  # flow ODE steps at inference
    # actions executed per chunk: 8 = image_every_steps re-plans on every image step (c = 32 included: its
    # first 8 run); a multiple of it (32 with c = 32) runs that many open loop (see _inference.py)
    execute_steps: int = 8
    input_noise_std: float = 0.03  # Gaussian noise on normalised proprio / previous actions in training
    # --- implementation
    attention_backend: str = "auto"  # "auto" (flex on CUDA, SDPA on CPU), "flex", "sdpa"
    init_std: float = 0.02

    def __post_init__(self) -> None:
        if isinstance(self.vision, dict):
            self.vision = VisionConfig(**self.vision)
        if self.attention_backend not in ATTENTION_BACKENDS:
            raise UnknownChoiceError("attention_backend", self.attention_backend, ATTENTION_BACKENDS)
        if self.seq_steps % self.image_every_steps:
            raise InvalidConfigError(
                f"seq_steps={self.seq_steps} must be a multiple of {self.image_every_steps}"
            )
        if self.d_model % self.n_head:
            raise InvalidConfigError(f"d_model={self.d_model} must be a multiple of n_head={self.n_head}")
        if self.execute_steps > self.chunk_size:
            raise InvalidConfigError(
                f"execute_steps={self.execute_steps} exceeds chunk_size={self.chunk_size}"
            )
        if self.execute_steps > self.image_every_steps and self.execute_steps % self.image_every_steps:
            raise InvalidConfigError(
                f"execute_steps={self.execute_steps} must be at most image_every_steps="
                f"{self.image_every_steps} or a multiple of it (chunks start on image steps)"
            )

    @property
    def n_cameras(self) -> int:
        return len(self.camera_names)

    @property
    def n_image_steps(self) -> int:
        return self.seq_steps // self.image_every_steps

    @property
    def image_tokens_per_step(self) -> int:
        return self.n_cameras * self.n_pool_queries

    @property
    def xattn_after(self) -> tuple[int, ...]:
        """Indices of the trunk blocks followed by a camera-specific cross-attention (1, 3, 5 by default)."""
        e = self.xattn_every
        return tuple(i for i in range(self.n_layer - 1) if (i + 1) % e == 0)

    @classmethod
    def tiny(cls, **overrides) -> PolicyConfig:
        """A few-thousand-parameter configuration with the same structure, for tests and CPU smoke runs."""
        kw = dict(
            image_hw=(24, 32),
            seq_steps=32,
            attn_window_steps=16,
            vision=VisionConfig(
                patch_size=8, embed_dim=32, depth=2, n_heads=2, crop_hw=(16, 32), layerscale_init=1.0
            ),
            n_layer=4,
            d_model=32,
            n_head=2,
            fourier_dim=16,
            chunk_pos_dim=16,
        )
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def small(cls, **overrides) -> PolicyConfig:
        """A CPU-sized configuration (0.54 M parameters) at the real camera resolution (`IMAGE_HW`, 168 x 224), for demos.

        28 px patches give a 6 x 8 grid over the full frame (no crop); 64-step windows are 2.1 s at 30 Hz
        (8 image steps). `tiny` uses 24 x 32 images, which the renderer does not produce.
        """
        kw = dict(
            image_hw=IMAGE_HW,
            seq_steps=64,
            attn_window_steps=16,
            vision=VisionConfig(
                patch_size=28, embed_dim=32, depth=2, n_heads=2, crop_hw=IMAGE_HW, layerscale_init=1.0
            ),
            n_layer=4,
            d_model=64,
            n_head=4,
            fourier_dim=32,
            chunk_pos_dim=32,
            n_euler_steps=5,
        )
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def experiment(cls, **overrides) -> PolicyConfig:
        """The CPU study's configuration (issue 19): 1.82 M parameters, all trained, at the real camera
        resolution (`IMAGE_HW`, 168 x 224, no crop) with the trainable convolutional encoder.

        - Vision: `VisionConfig(provider="conv")`: a stride-4 conv to 16 channels, a stride-7 patchify
          conv to 64-wide tokens, a 3x3 conv on the 6 x 8 grid and a 1x1 projection: 48 patch tokens per
          frame (0.09 M parameters; `spd_policy._conv_encoder`). DINOv3 weights cannot be downloaded here,
          so the encoder learns from the policy loss.
        - Sequence: 64 steps (2.1 s at 30 Hz, 8 image steps) with the published window of 32 steps, so
          the later half of every window sees a full 32-step history; chunks of 8 (c = 32 via
          `chunk_size=32`: targets past the window's end are left out of the loss).
        - Trunk: 4 blocks of width 128, 4 heads (both streams), one Perceiver-IO re-attention (after
          block 2), 10 Euler steps at inference as published.
        The ablation: `experiment(chunk_size=32)`, `experiment(attn_window_steps=1)` (`execute_steps=32`
        with c = 32 executes whole chunks open loop; by default the first 8 of each run). Parameter counts,
        CPU step times and inference times are in the README ("Experiment configuration").
        """
        kw = dict(
            image_hw=IMAGE_HW,
            seq_steps=64,
            attn_window_steps=32,
            vision=VisionConfig(
                provider="conv",
                patch_size=28,
                embed_dim=64,
                conv_channels=(16,),
                conv_strides=(4,),
                crop_hw=IMAGE_HW,
            ),
            n_layer=4,
            d_model=128,
            n_head=4,
            fourier_dim=64,
            chunk_pos_dim=64,
        )
        kw.update(overrides)
        return cls(**kw)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> PolicyConfig:
        d = dict(d)
        d["vision"] = VisionConfig(**d.get("vision", {}))  # its __post_init__ makes lists tuples
        for k in ("camera_names", "image_hw"):
            if k in d:
                d[k] = tuple(d[k])
        return cls(**d)


# ----------------------------------------------------------------------------------------------
# Rotary embedding on timestamps


def rope_cos_sin(pos_steps: torch.Tensor, head_dim: int, base: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., N) positions in steps -> cos, sin of shape (..., 1, N, head_dim), ready for (B, nh, N, hs)."""
    inv_freq = base ** (
        -torch.arange(0, head_dim, 2, device=pos_steps.device, dtype=torch.float32) / head_dim
    )
    angles = pos_steps.float()[..., None] * inv_freq  # (..., N, hs/2)
    angles = torch.cat((angles, angles), dim=-1).unsqueeze(-3)  # (..., 1, N, hs)
    return angles.cos(), angles.sin()


def apply_rope(x: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    x1, x2 = x.chunk(2, dim=-1)
    return (x * cos.to(x.dtype)) + (torch.cat((-x2, x1), dim=-1) * sin.to(x.dtype))


# ----------------------------------------------------------------------------------------------
# The attention mask, defined on timestamps


@dataclasses.dataclass
class TokenMeta:
    """Per-token facts the mask reads. N = tokens in the sequence (observation tokens first)."""

    pos_steps: torch.Tensor  # (B, N) float32, timestamp in steps (timestamps_s * rate_hz)
    is_obs: torch.Tensor  # (N,) bool, observation token (True) or chunk token (False)
    group: torch.Tensor  # (N,) int64, chunk index of chunk tokens, -1 for observation tokens
    valid: torch.Tensor  # (B, N) bool, token holds real data
    window_steps: int


def make_mask_mod(meta: TokenMeta, q_offset: int = 0) -> Callable:
    """mask_mod(b, h, q, kv) -> bool; works on FlexAttention's scalars and on broadcast index grids.

    `q_offset` shifts query indices (queries are the tokens q_offset... of the sequence).
    """
    pos, is_obs, group, valid, w = meta.pos_steps, meta.is_obs, meta.group, meta.valid, meta.window_steps

    def mask_mod(b, h, q_idx, kv_idx):
        q = q_idx + q_offset
        dt = pos[b, q] - pos[b, kv_idx]
        # half-step tolerance: timestamps need not sit exactly on the grid
        in_window = (dt > -0.5) & (dt < w - 0.5)
        obs_key = is_obs[kv_idx]
        same_chunk = (group[q] == group[kv_idx]) & ~is_obs[q]
        allowed = valid[b, kv_idx] & torch.where(obs_key, in_window, same_chunk)
        return allowed | (q == kv_idx)

    return mask_mod


def dense_mask(meta: TokenMeta, n_q: int, q_offset: int = 0) -> torch.Tensor:
    """The same mask as a dense (B, 1, n_q, N) bool tensor for SDPA."""
    B, N = meta.pos_steps.shape
    dev = meta.pos_steps.device
    b = torch.arange(B, device=dev).view(B, 1, 1)
    q = torch.arange(n_q, device=dev).view(1, n_q, 1)
    kv = torch.arange(N, device=dev).view(1, 1, N)
    return make_mask_mod(meta, q_offset)(b, None, q, kv).unsqueeze(1)


@cache
def _compiled_flex() -> Callable:
    from torch.nn.attention.flex_attention import flex_attention

    return torch.compile(flex_attention, dynamic=False)


class Attention:
    """Masked attention over one sequence; built once per forward, shared by all layers.

    backend "flex": a FlexAttention block mask (compiled on CUDA, eager reference kernel on CPU, which
    has no backward there); backend "sdpa": the exact dense boolean mask through scaled_dot_product_attention.
    """

    def __init__(self, meta: TokenMeta, backend: str, n_q: int, q_offset: int = 0) -> None:
        self.backend = backend
        N = meta.pos_steps.shape[1]
        if backend == "flex":
            from torch.nn.attention.flex_attention import create_block_mask

            B = meta.pos_steps.shape[0]
            dev = meta.pos_steps.device
            self.block_mask = create_block_mask(make_mask_mod(meta, q_offset), B, None, n_q, N, device=dev)
        elif backend == "sdpa":
            self.mask = dense_mask(meta, n_q, q_offset)
        else:
            raise UnknownChoiceError("attention backend", backend, ("flex", "sdpa"))

    def __call__(self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        if self.backend == "flex":
            from torch.nn.attention.flex_attention import flex_attention

            if q.is_cuda and not torch.compiler.is_compiling():  # inside a compiled region: traced as is
                return _compiled_flex()(q, k, v, block_mask=self.block_mask)
            return flex_attention(q, k, v, block_mask=self.block_mask)
        return F.scaled_dot_product_attention(q, k, v, attn_mask=self.mask)


def resolve_backend(backend: str, device: torch.device) -> str:
    if backend == "auto":
        return "flex" if device.type == "cuda" else "sdpa"
    return backend


# ----------------------------------------------------------------------------------------------
# Building blocks


class MLP(nn.Module):
    def __init__(self, d_in: int, d_hidden: int, d_out: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(d_in, d_hidden, bias=False)
        self.fc2 = nn.Linear(d_hidden, d_out, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(F.gelu(self.fc1(x), approximate="tanh"))


class StreamLayer(nn.Module):
    """One stream's weights (observation or action expert) in one trunk block.

    With `has_output=False` (the observation stream of the last block) only keys and values are
    made: nothing downstream reads that block's observation outputs.
    """

    def __init__(self, cfg: PolicyConfig, has_output: bool = True) -> None:
        super().__init__()
        d = cfg.d_model
        self.n_head = cfg.n_head
        self.has_output = has_output
        self.norm1 = nn.LayerNorm(d, eps=cfg.norm_eps)
        self.qkv = nn.Linear(d, 3 * d, bias=False)
        if has_output:
            self.proj = nn.Linear(d, d, bias=False)
            self.norm2 = nn.LayerNorm(d, eps=cfg.norm_eps)
            self.mlp = MLP(d, cfg.mlp_ratio * d, d)

    def qkv_heads(self, x: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor):
        """(B, N, C) -> q, k, v each (B, nh, N, hs), RoPE applied to q and k."""
        B, N, C = x.shape
        qkv = self.qkv(self.norm1(x)).view(B, N, 3, self.n_head, C // self.n_head).permute(2, 0, 3, 1, 4)
        q, k, v = qkv.unbind(0)  # (B, nh, N, hs)
        return apply_rope(q, cos, sin), apply_rope(k, cos, sin), v

    def finish(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Residual after attention output y (B, nh, N, hs), then the MLP."""
        B, nh, N, hs = y.shape
        x = x + self.proj(y.transpose(1, 2).reshape(B, N, nh * hs))
        return x + self.mlp(self.norm2(x))


class TrunkBlock(nn.Module):
    """Observation stream (base weights) + action stream (action-expert weights) in one attention."""

    def __init__(self, cfg: PolicyConfig, last: bool) -> None:
        super().__init__()
        self.obs = StreamLayer(cfg, has_output=not last)
        self.act = StreamLayer(cfg)

    def forward(self, h_obs, h_act, rope_obs, rope_act, attend: Attention):
        q_o, k_o, v_o = self.obs.qkv_heads(h_obs, *rope_obs)
        q_a, k_a, v_a = self.act.qkv_heads(h_act, *rope_act)
        k, v = torch.cat((k_o, k_a), dim=2), torch.cat((v_o, v_a), dim=2)  # (B, nh, N_o + N_a, hs)
        if self.obs.has_output:
            y = attend(torch.cat((q_o, q_a), dim=2), k, v)
            n_o = h_obs.shape[1]
            return self.obs.finish(h_obs, y[:, :, :n_o]), self.act.finish(h_act, y[:, :, n_o:])
        return h_obs, self.act.finish(h_act, attend(q_a, k, v))  # last block: chunk queries only


class CrossAttention(nn.Module):
    """Tokens (B, Q, D) attend to a patch bank (B, P, E): pooling and the Perceiver-IO re-attention."""

    def __init__(self, cfg: PolicyConfig) -> None:
        super().__init__()
        d, e = cfg.d_model, cfg.vision.embed_dim
        self.n_head = cfg.n_head
        self.norm_q = nn.LayerNorm(d, eps=cfg.norm_eps)
        self.norm_kv = nn.LayerNorm(e, eps=cfg.norm_eps)
        self.q = nn.Linear(d, d, bias=False)
        self.kv = nn.Linear(e, 2 * d, bias=False)
        self.proj = nn.Linear(d, d, bias=False)

    def forward(self, x: torch.Tensor, patches: torch.Tensor) -> torch.Tensor:
        B, Q, D = x.shape
        P = patches.shape[1]
        nh, hs = self.n_head, D // self.n_head
        q = self.q(self.norm_q(x)).view(B, Q, nh, hs).transpose(1, 2)  # (B, nh, Q, hs)
        k, v = self.kv(self.norm_kv(patches)).view(B, P, 2, nh, hs).permute(2, 0, 3, 1, 4).unbind(0)
        y = F.scaled_dot_product_attention(q, k, v)  # (B, nh, Q, hs)
        return x + self.proj(y.transpose(1, 2).reshape(B, Q, D))


def sinusoidal(x: torch.Tensor, dim: int, max_period: float = 10_000.0) -> torch.Tensor:
    """(...,) -> (..., dim) transformer sin/cos embedding of x."""
    freqs = max_period ** (-torch.arange(dim // 2, device=x.device, dtype=torch.float32) / (dim // 2))
    ang = x.float()[..., None] * freqs
    return torch.cat((ang.sin(), ang.cos()), dim=-1)


class FlowEmbedding(nn.Module):
    """Gaussian Fourier embedding of t and sinusoidal chunk position, each through a 2-layer MLP."""

    def __init__(self, cfg: PolicyConfig) -> None:
        super().__init__()
        d = cfg.d_model
        g = torch.Generator().manual_seed(0)
        freqs = torch.randn(cfg.fourier_dim // 2, generator=g, device="cpu") * cfg.fourier_sigma
        self.register_buffer("fourier_freqs", freqs.to(torch.get_default_device()), persistent=True)
        self.time_mlp = MLP(cfg.fourier_dim, d, d)
        self.pos_mlp = MLP(cfg.chunk_pos_dim, d, d)
        self.register_buffer(
            "chunk_pos", sinusoidal(torch.arange(cfg.chunk_size), cfg.chunk_pos_dim), persistent=False
        )

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        """t (B, M) in [0, 1] -> (B, M, c, D) embedding added to the M chunks' c tokens."""
        ang = 2 * math.pi * t.float()[..., None] * self.fourier_freqs
        time_emb = self.time_mlp(torch.cat((ang.sin(), ang.cos()), dim=-1))  # (B, M, D)
        pos_emb = self.pos_mlp(self.chunk_pos.to(time_emb.dtype))  # (c, D)
        return time_emb[:, :, None, :] + pos_emb


# ----------------------------------------------------------------------------------------------
# Token layout


@dataclasses.dataclass
class TokenLayout:
    """Static placement of the tokens of one window; observation tokens are ordered by time.

    Per timestep s*8+i: [proprio, prev_action] then, when i == 0, the 12 image tokens (camera-major).
    """

    obs_step: torch.Tensor  # (N_o,) int64 timestep of each observation token
    obs_perm: torch.Tensor  # (N_o,) int64 index into cat(proprio tokens, prev tokens, image tokens)
    img_index: torch.Tensor  # (S*K*Q,) int64 positions of image tokens, ordered (s, k, q)
    act_step: torch.Tensor  # (M*c,) int64 timestep of each chunk token (its chunk's image step)
    act_group: torch.Tensor  # (M*c,) int64 chunk index
    target_step: torch.Tensor  # (M, c) int64 timestep each chunk token predicts

    @classmethod
    def build(cls, cfg: PolicyConfig) -> TokenLayout:
        T, e, n_img = cfg.seq_steps, cfg.image_every_steps, cfg.image_tokens_per_step
        S, c = cfg.n_image_steps, cfg.chunk_size
        steps, perm, img_index = [], [], []
        for t in range(T):
            steps += [t, t]
            perm += [t, T + t]
            if t % e == 0:
                s = t // e
                img_index += range(len(perm), len(perm) + n_img)
                perm += [2 * T + s * n_img + j for j in range(n_img)]
                steps += [t] * n_img
        chunk_steps = torch.arange(S) * e
        return cls(
            obs_step=torch.tensor(steps),
            obs_perm=torch.tensor(perm),
            img_index=torch.tensor(img_index),
            act_step=chunk_steps.repeat_interleave(c),
            act_group=torch.arange(S).repeat_interleave(c),
            target_step=chunk_steps[:, None] + torch.arange(c),
        )

    def to(self, device) -> TokenLayout:
        return TokenLayout(**{f.name: getattr(self, f.name).to(device) for f in dataclasses.fields(self)})


# ----------------------------------------------------------------------------------------------
# The policy


@dataclasses.dataclass
class Observations:
    """Embedded observation tokens of a window, ready for the trunk."""

    h_obs: torch.Tensor  # (B, N_o, D)
    patches: torch.Tensor  # (B, S, K, P, E) encoder patch features (+ learned patch position)
    pos_steps: torch.Tensor  # (B, T) float32 timestamps in steps, relative to the window's first step
    valid: torch.Tensor  # (B, T) bool


class Policy(nn.Module):
    """Image encoder (frozen DINOv3, or the trainable conv encoder) + pooling + Perceiver-IO re-attention
    + two-stream causal trunk + flow head."""

    def __init__(self, cfg: PolicyConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d, e, K = cfg.d_model, cfg.vision.embed_dim, cfg.n_cameras
        self.encoder = build_encoder(cfg.vision)  # DINOv3: frozen, eval; "conv": trained with the rest
        # vision pooling: 4 learnable queries per camera, one shared cross-attention
        self.patch_pos = nn.Parameter(torch.zeros(cfg.vision.n_patches, e))
        self.pool_queries = nn.Parameter(torch.zeros(K, cfg.n_pool_queries, d))
        self.pool = CrossAttention(cfg)
        # camera-specific Perceiver-IO cross-attention after trunk blocks cfg.xattn_after
        self.xattn = nn.ModuleList(
            [nn.ModuleList([CrossAttention(cfg) for _ in range(K)]) for _ in cfg.xattn_after]
        )
        # modality-specific input projections (observation stream)
        self.proprio_in = nn.Linear(cfg.proprio_dim, d)
        self.prev_action_in = nn.Linear(cfg.action_dim, d)
        self.image_in = nn.Linear(d, d)
        # trunk; each block holds the base (observation) and the action-expert weights
        self.blocks = nn.ModuleList([TrunkBlock(cfg, last=i == cfg.n_layer - 1) for i in range(cfg.n_layer)])
        # action expert: input/output projections and the flow embeddings
        self.action_in = nn.Linear(cfg.action_dim, d)
        self.flow_embed = FlowEmbedding(cfg)
        self.action_norm = nn.LayerNorm(d, eps=cfg.norm_eps)
        self.action_out = nn.Linear(d, cfg.action_dim)
        self._layout: dict[str, TokenLayout] = {}
        self._init_weights()

    def _init_weights(self) -> None:
        for name, m in self.named_modules():
            if name.startswith("encoder"):
                continue
            if isinstance(m, nn.Linear):
                nn.init.normal_(m.weight, std=self.cfg.init_std)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
        nn.init.normal_(self.pool_queries, std=self.cfg.init_std)
        nn.init.normal_(self.patch_pos, std=self.cfg.init_std)
        nn.init.zeros_(self.action_out.weight)

    def layout(self, device: torch.device) -> TokenLayout:
        key = str(device)
        if key not in self._layout:
            self._layout[key] = TokenLayout.build(self.cfg).to(device)
        return self._layout[key]

    # --- observation side

    def encode_images(self, images_u8: torch.Tensor) -> torch.Tensor:
        """(..., 3, H, W) uint8 -> (..., P, E) encoder patch features.

        A frozen (DINOv3) encoder runs in eval mode without gradients; the trainable conv encoder
        follows the policy's mode and builds its graph whenever gradients are on (training).
        """
        trainable = self.cfg.vision.trainable
        lead = images_u8.shape[:-3]
        self.encoder.train(self.training and trainable)
        dev = images_u8.device.type
        dtype = torch.get_autocast_dtype(dev) if torch.is_autocast_enabled(dev) else torch.float32
        with torch.set_grad_enabled(trainable and torch.is_grad_enabled()):
            x = self.encoder.preprocess(images_u8.reshape(-1, *images_u8.shape[-3:]), dtype)
            return self.encoder(x).reshape(*lead, self.cfg.vision.n_patches, -1)

    def pool_patches(self, patches: torch.Tensor) -> torch.Tensor:
        """(B, S, K, P, E) patches -> (B, S, K, Q, D) pooled tokens."""
        B, S, K, P, E = patches.shape
        q = (
            self.pool_queries.to(patches.dtype)
            .expand(B * S, -1, -1, -1)
            .reshape(B * S * K, -1, self.cfg.d_model)
        )
        return self.pool(q, patches.reshape(B * S * K, P, E)).view(B, S, K, -1, self.cfg.d_model)

    def perceiver(self, level: int, img: torch.Tensor, patches: torch.Tensor) -> torch.Tensor:
        """Camera-specific re-attention: img (B, S, K, Q, D), patches (B, S, K, P, E) -> img."""
        B, S, K, Q, D = img.shape
        out = [
            self.xattn[level][k](img[:, :, k].reshape(B * S, Q, D), patches[:, :, k].flatten(0, 1))
            for k in range(K)
        ]
        return torch.stack(out, dim=1).view(B, S, K, Q, D) if S else img

    def embed_observations(self, batch: PolicyBatch, add_noise: bool = False) -> Observations:
        cfg = self.cfg
        if batch.image_features is not None:
            patches = batch.image_features
        else:
            patches = self.encode_images(batch.images)  # (B, S, K, P, E)
        patches = patches.to(self.patch_pos.dtype) + self.patch_pos
        proprio, prev = batch.proprio, batch.prev_action
        if add_noise and cfg.input_noise_std > 0:
            proprio = proprio + cfg.input_noise_std * torch.randn_like(proprio)
            prev = prev + cfg.input_noise_std * torch.randn_like(prev)
        img = self.image_in(self.pool_patches(patches))  # (B, S, K, Q, D)
        tokens = torch.cat((self.proprio_in(proprio), self.prev_action_in(prev), img.flatten(1, 3)), dim=1)
        lay = self.layout(proprio.device)
        ts = batch.timestamps_s
        pos = ((ts - ts[:, :1]) * cfg.rate_hz).float()
        return Observations(h_obs=tokens[:, lay.obs_perm], patches=patches, pos_steps=pos, valid=batch.valid)

    # --- trunk

    def token_meta(self, obs: Observations) -> TokenMeta:
        lay = self.layout(obs.pos_steps.device)
        steps = torch.cat((lay.obs_step, lay.act_step))
        n_o = lay.obs_step.numel()
        is_obs = torch.arange(steps.numel(), device=steps.device) < n_o
        group = torch.cat((torch.full_like(lay.obs_step, -1), lay.act_group))
        return TokenMeta(
            pos_steps=obs.pos_steps[:, steps],
            is_obs=is_obs,
            group=group,
            valid=obs.valid[:, steps],
            window_steps=self.cfg.attn_window_steps,
        )

    def velocity(self, obs: Observations, x_t: torch.Tensor, t: torch.Tensor, backend: str | None = None):
        """Full forward. x_t (B, M, c, A) noised chunks, t (B, M) flow times -> v (B, M, c, A)."""
        cfg = self.cfg
        B, M, c, A = x_t.shape
        lay = self.layout(x_t.device)
        h_obs = obs.h_obs
        h_act = (self.action_in(x_t) + self.flow_embed(t).to(x_t.dtype)).reshape(B, M * c, -1)
        meta = self.token_meta(obs)
        n_o, n = h_obs.shape[1], meta.pos_steps.shape[1]
        backend = resolve_backend(backend or cfg.attention_backend, x_t.device)
        attend_all = Attention(meta, backend, n_q=n)
        attend_act = Attention(meta, backend, n_q=n - n_o, q_offset=n_o)
        hs = cfg.d_model // cfg.n_head
        rope_obs = rope_cos_sin(obs.pos_steps[:, lay.obs_step], hs, cfg.rope_base)
        rope_act = rope_cos_sin(obs.pos_steps[:, lay.act_step], hs, cfg.rope_base)
        S, K, Q = cfg.n_image_steps, cfg.n_cameras, cfg.n_pool_queries
        for i, block in enumerate(self.blocks):
            attend = attend_all if block.obs.has_output else attend_act
            h_obs, h_act = block(h_obs, h_act, rope_obs, rope_act, attend)
            if i in cfg.xattn_after:
                img = h_obs[:, lay.img_index].view(B, S, K, Q, -1)
                img = self.perceiver(cfg.xattn_after.index(i), img, obs.patches)
                h_obs = h_obs.index_copy(1, lay.img_index, img.reshape(B, S * K * Q, -1))
        return self.action_out(self.action_norm(h_act)).view(B, M, c, A)

    # --- training and sampling

    def chunk_targets(self, batch: PolicyBatch) -> tuple[torch.Tensor, torch.Tensor]:
        """-> targets (B, M, c, A) and their validity (B, M, c) (False past T or on invalid steps)."""
        lay = self.layout(batch.actions.device)
        T = batch.actions.shape[1]
        idx = lay.target_step.clamp(max=T - 1)  # (M, c)
        inside = lay.target_step < T
        valid = batch.valid[:, idx] & inside & batch.valid[:, lay.target_step[:, :1]]
        return batch.actions[:, idx], valid

    def loss(self, batch: PolicyBatch, backend: str | None = None) -> dict[str, torch.Tensor]:
        """Flow-matching loss, all chunks in parallel with independent t ~ U[0, 1].

        x_t = (1 - t) x0 + t x1 with x0 ~ N(0, I), x1 the action chunk; the target is v = x1 - x0.
        """
        obs = self.embed_observations(batch, add_noise=self.training)
        x1, valid = self.chunk_targets(batch)
        B, M = x1.shape[:2]
        x0 = torch.randn_like(x1)
        t = torch.rand(B, M, device=x1.device)
        tt = t[..., None, None]
        x_t = (1 - tt) * x0 + tt * x1
        v = self.velocity(obs, x_t, t, backend)
        err = (v.float() - (x1 - x0)).pow(2).mean(-1)  # (B, M, c)
        w = valid.float()
        loss = (err * w).sum() / w.sum().clamp(min=1.0)
        return {"loss": loss, "n_targets": w.sum()}

    def forward(self, batch: PolicyBatch) -> dict[str, torch.Tensor]:
        """Training forward (what DDP wraps): the flow-matching loss of `batch`."""
        return self.loss(batch)

    @torch.no_grad()
    def sample_actions(
        self, batch: PolicyBatch, noise: torch.Tensor | None = None, backend: str | None = None
    ) -> torch.Tensor:
        """Integrate the flow ODE with cfg.n_euler_steps Euler steps for every chunk of the window,
        each step a full forward pass. noise (B, M, c, A) -> actions (B, M, c, A)."""
        cfg = self.cfg
        obs = self.embed_observations(batch)
        B, M = batch.proprio.shape[0], cfg.n_image_steps
        x = (
            noise
            if noise is not None
            else torch.randn(B, M, cfg.chunk_size, cfg.action_dim, device=obs.h_obs.device)
        )
        dt = 1.0 / cfg.n_euler_steps
        for i in range(cfg.n_euler_steps):
            t = torch.full((B, M), i * dt, device=x.device)
            x = x + dt * self.velocity(obs, x, t, backend).float()
        return x


# ----------------------------------------------------------------------------------------------
# Regional compilation


def compile_regions(
    model: Policy, encoder: bool = True, mode: str | None = None, backend: str = "inductor"
) -> list[str]:
    """torch.compile each repeated block in place (`Module.compile`): the trunk blocks, the pooling and
    Perceiver-IO cross-attentions and, with `encoder`, the frozen encoder's blocks.

    Identical blocks share one compiled graph (parameters are graph inputs), so a cold start compiles
    a handful of small graphs instead of the whole model; inside each region norms, RoPE, GELU,
    residuals and dtype casts fuse into few kernels, forward and backward. Module names, parameters and
    checkpoints are unchanged. Returns the names of the compiled modules.
    """
    names = []
    for name, m in model.named_modules():
        is_block = isinstance(m, (TrunkBlock, CrossAttention))
        if is_block or (encoder and name.startswith("encoder.") and type(m).__name__ == "SelfAttentionBlock"):
            m.compile(dynamic=False, mode=mode, backend=backend)
            names.append(name)
    return names


def strip_compiled(model: nn.Module) -> nn.Module:
    """Undo `compile_regions` / `Module.compile` and instance-level `forward` overrides (torch.compile'd
    forwards set by the trainer) on `model` in place, e.g. on a deep copy whose compiled wrappers would
    still call the original's modules."""
    for m in model.modules():
        m._compiled_call_impl = None
        m.__dict__.pop("forward", None)
    return model


# ----------------------------------------------------------------------------------------------
# Parameter counts


def count_parameters(model: Policy) -> dict[str, int]:
    """Parameter counts by part: total, vision_encoder, action_expert, trunk_base, vision_pooling, other."""
    parts = {"vision_encoder": 0, "action_expert": 0, "trunk_base": 0, "vision_pooling": 0, "other": 0}
    for name, p in model.named_parameters():
        if name.startswith("encoder."):
            parts["vision_encoder"] += p.numel()
        elif ".act." in name or name.startswith(("action_", "flow_embed.")):
            parts["action_expert"] += p.numel()
        elif name.startswith("blocks."):
            parts["trunk_base"] += p.numel()
        elif name.startswith(("xattn.", "pool", "patch_pos")):
            parts["vision_pooling"] += p.numel()
        else:
            parts["other"] += p.numel()
    return {"total": sum(parts.values()), **parts}


def format_parameter_counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v / 1e6:.2f}M" for k, v in counts.items())


if __name__ == "__main__":  # python -m spd_policy._model: the published configuration's parameter counts
    with torch.device("meta"):
        print(format_parameter_counts(count_parameters(Policy(PolicyConfig()))))
