"""Incremental inference over a rolling KV cache matched to the attention window.

Each control tick appends that tick's observation tokens (proprio, previous action and, on image
ticks, the 12 pooled camera tokens) to a per-layer ring buffer of keys and values; the ring holds as
many tokens as fit in one window (`2 * W + ceil(W / 8) * 12` = 112 for W = 32), so a token is only
overwritten after it has left every future query's window. Slots are masked by their timestamps, the
same rule the training mask uses, so the engine reproduces a full forward pass over the same history
(tests/test_inference.py). On image ticks (chunk boundaries) it integrates the flow ODE with
`n_euler_steps` Euler steps, the chunk tokens attending to the cache and to each other, and emits the
first `execute_steps` actions of the `chunk_size` it denoised.

Which actions run (the c ablation): by default (`execute_steps` = 8 = `image_every_steps`) a chunk is
denoised on every image tick and its first 8 actions are executed, for c = 8 and for c = 32 alike
(receding horizon: with c = 32 the last 24 predicted actions are never executed, and the policy re-plans
every 8 steps as with c = 8). With `execute_steps` a multiple of `image_every_steps` (e.g. 32 with
c = 32), `step` denoises only on every (execute_steps / 8)-th image tick and returns `execute_steps`
actions, which run open loop until the next; images are still observed (cached) every 8 steps.

On CUDA (defaults) the engine runs a private copy of the policy whose matrix weights are stored in
bf16 once (autocast would cast the float32 weights again in every call; the values are the same), the
repeated pieces (each trunk layer's observation step, the Euler step of the action expert, the
encoder blocks, the cross-attentions) are torch.compile'd so that norms, RoPE, casts, residuals and
GELU fuse, and the three static-shape programs (tick, image tick, denoise) are captured as CUDA graphs
and replayed. On CPU the programs run eagerly in float32 on the caller's model.

    engine = InferenceEngine(policy)            # policy: a trained Policy (EMA weights), eval mode
    engine.reset()
    for tick in control_loop:                    # 30 Hz, all inputs normalised as in training
        actions = engine.step(proprio, prev_action, timestamp_s, images=frames_or_None)
        if actions is not None:                  # (B, 8, 56) on image ticks
            ...
"""

from __future__ import annotations

import contextlib
import copy
import math

import torch
import torch.nn.functional as F
from torch import nn

from spd_policy._errors import SpdPolicyError
from spd_policy._model import Policy, StreamLayer, compile_regions, rope_cos_sin, strip_compiled

_EMPTY_POS = -1.0e9  # position of an empty cache slot: outside every window


def _obs_layer(
    layer: StreamLayer,
    h: torch.Tensor,
    cos: torch.Tensor,
    sin: torch.Tensor,
    k_cache: torch.Tensor,
    v_cache: torch.Tensor,
    slots: torch.Tensor,
    mask: torch.Tensor,
) -> torch.Tensor:
    """One trunk layer's observation stream for n new tokens h (B, n, D): write their keys and values
    into the layer's ring (B, nh, C, hs) at `slots`, attend to the ring, return the layer's output
    (h itself for the last layer, which only makes keys and values)."""
    q, k, v = layer.qkv_heads(h, cos, sin)  # (B, nh, n, hs)
    k_cache.index_copy_(2, slots, k.to(k_cache.dtype))
    v_cache.index_copy_(2, slots, v.to(v_cache.dtype))
    if not layer.has_output:
        return h
    y = F.scaled_dot_product_attention(q, k_cache.to(q.dtype), v_cache.to(q.dtype), attn_mask=mask)
    return layer.finish(h, y)


def _euler_step(
    model: Policy,
    x: torch.Tensor,
    flow_emb: torch.Tensor,
    dt: float,
    cos: torch.Tensor,
    sin: torch.Tensor,
    k_caches: list[torch.Tensor],
    v_caches: list[torch.Tensor],
    mask: torch.Tensor,
) -> torch.Tensor:
    """One Euler step of the flow ODE for a chunk x (B, c, A) with the flow embedding of its time t,
    flow_emb (B, c, D): the chunk tokens attend to every layer's ring and to each other;
    -> x + dt * v (float32)."""
    h = model.action_in(x) + flow_emb  # (B, c, D)
    for i, block in enumerate(model.blocks):
        q, k, v = block.act.qkv_heads(h, cos, sin)
        kk = torch.cat((k_caches[i].to(q.dtype), k), dim=2)
        vv = torch.cat((v_caches[i].to(q.dtype), v), dim=2)
        h = block.act.finish(h, F.scaled_dot_product_attention(q, kk, vv, attn_mask=mask))
    return x + dt * model.action_out(model.action_norm(h)).float()


class InferenceEngine:
    """Rolling-KV-cache policy inference for `batch_size` robots sharing one clock.

    Options (None = the default for the model's device):
    - `use_cuda_graphs`: capture the three programs as CUDA graphs (default: on CUDA).
    - `autocast_dtype`: "auto" = bf16 on CUDA, float32 (None) on CPU; or a dtype.
    - `cast_weights`: run a private copy of the policy whose Linear weights and biases (the patch
      embedding's too) are stored in `autocast_dtype`, exactly the values autocast computes with, cast
      once instead of in every call (default: whenever autocast is on). Norms, buffers and the other
      parameters stay float32. The copy is taken at construction: after changing the caller's weights,
      call `refresh_weights()`.
    - `compile`: torch.compile the repeated pieces of the programs (default: off). Opt-in because it is
      not yet measured or tested on a GPU (every device call of its session failed to start; the
      launch-count prediction is in the README); the first construction compiles for a while (tens of
      seconds for the published model). If compiling or capturing fails, the engine falls back to eager
      programs and says why in `compile_error`.
    """

    def __init__(
        self,
        model: Policy,
        batch_size: int = 1,
        *,
        use_cuda_graphs: bool | None = None,
        autocast_dtype: torch.dtype | str | None = "auto",
        cast_weights: bool | None = None,
        compile: bool | None = None,
    ) -> None:
        cfg = model.cfg
        self.cfg = cfg
        self.device = next(model.parameters()).device
        on_cuda = self.device.type == "cuda"
        self.use_cuda_graphs = on_cuda if use_cuda_graphs is None else use_cuda_graphs
        if autocast_dtype == "auto":  # bf16 on CUDA, float32 on CPU
            autocast_dtype = torch.bfloat16 if on_cuda else None
        self.autocast_dtype = autocast_dtype
        self.cast_weights = (autocast_dtype is not None) if cast_weights is None else cast_weights
        if self.cast_weights and autocast_dtype is None:
            raise ValueError("cast_weights=True needs an autocast_dtype (e.g. torch.bfloat16)")
        self.compile = False if compile is None else compile
        self.compile_error: str | None = None
        self.source_model = model.eval()
        self.model = self._private_model(model) if (self.cast_weights or self.compile) else model.eval()
        B, L, H = batch_size, cfg.n_layer, cfg.n_head
        hs = cfg.d_model // H
        W = cfg.attn_window_steps
        self.batch_size = B
        self.capacity = 2 * W + math.ceil(W / cfg.image_every_steps) * cfg.image_tokens_per_step
        dt = self.autocast_dtype or torch.float32
        dev = self.device
        # one ring per layer (separate tensors: compiled steps update them in place)
        self.k_cache = [torch.zeros(B, H, self.capacity, hs, device=dev, dtype=dt) for _ in range(L)]
        self.v_cache = [torch.zeros_like(k) for k in self.k_cache]
        self.slot_pos = torch.full((self.capacity,), _EMPTY_POS, device=dev)  # (C,) steps
        self.ptr = torch.zeros((), dtype=torch.long, device=dev)
        self.origin_s: float | None = None
        self._last_pos: float | None = None
        # static inputs (CUDA graphs read these buffers)
        A, K = cfg.action_dim, cfg.n_cameras
        h, w = cfg.image_hw
        self._proprio = torch.zeros(B, cfg.proprio_dim, device=dev)
        self._prev = torch.zeros(B, A, device=dev)
        self._pos = torch.zeros(1, device=dev)
        self._images = torch.zeros(B, K, 3, h, w, dtype=torch.uint8, device=dev)
        self._noise = torch.zeros(B, cfg.chunk_size, A, device=dev)
        self._actions = torch.zeros(B, cfg.execute_steps, A, device=dev)
        n_steps = cfg.n_euler_steps
        flow_t = [i * (1.0 / n_steps) for i in range(n_steps)]  # the flow times of Policy.sample_actions
        self._flow_t = torch.tensor(flow_t, device=dev).view(1, n_steps)
        self._graphs: dict[str, torch.cuda.CUDAGraph] = {}
        self.act_every_image_ticks = max(1, cfg.execute_steps // cfg.image_every_steps)
        """`step` denoises on every this-many-th image tick (1 unless execute_steps > image_every_steps)."""
        self._image_ticks = 0
        self._obs_layer, self._euler_step = _obs_layer, _euler_step
        if self.compile:
            self._compile()
        if self.use_cuda_graphs:
            try:
                self._capture()
            except Exception as e:
                if not self.compile:
                    raise
                self._fall_back_to_eager(e)
                self._capture()
        self.reset()

    # --- public API

    def reset(self) -> None:
        """Forget the history (new episode)."""
        for k, v in zip(self.k_cache, self.v_cache, strict=True):
            k.zero_()
            v.zero_()
        self.slot_pos.fill_(_EMPTY_POS)
        self.ptr.zero_()
        self.origin_s = None
        self._last_pos = None
        self._image_ticks = 0

    @torch.no_grad()
    def refresh_weights(self) -> None:
        """Copy the caller's current weights into the engine's private copy (in place: graphs stay valid)."""
        if self.model is self.source_model:
            return
        own = dict(self.model.named_parameters())
        for name, p in self.source_model.named_parameters():
            own[name].copy_(p)
        own_buffers = dict(self.model.named_buffers())
        for name, b in self.source_model.named_buffers():
            own_buffers[name].copy_(b)

    @torch.no_grad()
    def observe(
        self,
        proprio: torch.Tensor,
        prev_action: torch.Tensor,
        timestamp_s: float,
        images: torch.Tensor | None = None,
    ) -> None:
        """Append one tick: proprio, prev_action (B, 56) normalised; images (B, K, 3, H, W) uint8 or None."""
        if self.origin_s is None:
            self.origin_s = float(timestamp_s)
            self._last_pos = None
        pos = (float(timestamp_s) - self.origin_s) * self.cfg.rate_hz
        if self._last_pos is not None and pos - self._last_pos < 0.5:
            # the ring holds one window of ticks on the 30 Hz grid; faster or backward ticks would overwrite
            # tokens still inside the window
            raise SpdPolicyError(
                f"tick at {timestamp_s:.4f} s is {(pos - self._last_pos) / self.cfg.rate_hz * 1e3:.1f} ms after the "
                f"previous one; ticks must advance by at least half a step (1 / {self.cfg.rate_hz:g} s grid)"
            )
        self._last_pos = pos
        self._proprio.copy_(proprio)
        self._prev.copy_(prev_action)
        self._pos.fill_(pos)
        if images is not None:
            self._images.copy_(images)
        self._run("observe_images" if images is not None else "observe")

    @torch.no_grad()
    def act(self, noise: torch.Tensor | None = None) -> torch.Tensor:
        """Denoise a chunk at the last observed timestamp -> (B, execute_steps, 56) normalised actions."""
        if noise is None:
            self._noise.normal_()
        else:
            self._noise.copy_(noise)
        self._run("act")
        return self._actions.clone()

    def step(
        self,
        proprio: torch.Tensor,
        prev_action: torch.Tensor,
        timestamp_s: float,
        images: torch.Tensor | None = None,
        noise: torch.Tensor | None = None,
    ) -> torch.Tensor | None:
        """One control tick; on image ticks that start a chunk (every image tick, or every
        `act_every_image_ticks`-th) returns the next (B, execute_steps, A) actions, else None."""
        self.observe(proprio, prev_action, timestamp_s, images)
        if images is None:
            return None
        self._image_ticks += 1
        if (self._image_ticks - 1) % self.act_every_image_ticks:
            return None
        return self.act(noise)

    # --- the engine's model: a private bf16 copy, compiled regions

    def _private_model(self, model: Policy) -> Policy:
        m = strip_compiled(copy.deepcopy(model)).eval()
        m.requires_grad_(False)
        if self.cast_weights:
            for mod in m.modules():
                if isinstance(mod, (nn.Linear, nn.Conv2d)):
                    for p in list(mod.parameters(recurse=False)):
                        p.data = p.data.to(self.autocast_dtype)
        return m

    def _compile(self) -> None:
        compile_regions(self.model, encoder=True)  # encoder blocks and cross-attentions, in the private copy
        self._obs_layer = torch.compile(_obs_layer, dynamic=False)
        self._euler_step = torch.compile(_euler_step, dynamic=False)

    def _fall_back_to_eager(self, error: Exception) -> None:
        self.compile_error = f"{type(error).__name__}: {error}"
        self.compile = False
        strip_compiled(self.model)
        self._obs_layer, self._euler_step = _obs_layer, _euler_step
        self._graphs.clear()

    # --- the three static programs

    def _autocast(self):
        if self.autocast_dtype is None:
            return contextlib.nullcontext()
        return torch.autocast(self.device.type, dtype=self.autocast_dtype, cache_enabled=False)

    def _run(self, name: str) -> None:
        if name in self._graphs:
            self._graphs[name].replay()
            return
        with self._autocast():
            self._programs()[name]()

    def _programs(self):
        return {
            "observe": lambda: self._observe(with_images=False),
            "observe_images": lambda: self._observe(with_images=True),
            "act": self._act,
        }

    def _window_mask(self) -> torch.Tensor:
        dt = self._pos - self.slot_pos  # (C,)
        return ((dt > -0.5) & (dt < self.cfg.attn_window_steps - 0.5)).view(1, 1, 1, -1)

    def _rope(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        """cos, sin of the current position for n tokens, in the compute dtype (cast once, not per layer)."""
        cfg = self.cfg
        cos, sin = rope_cos_sin(self._pos.expand(n), cfg.d_model // cfg.n_head, cfg.rope_base)
        dt = self.autocast_dtype or torch.float32
        return cos.to(dt), sin.to(dt)

    def _observe(self, with_images: bool) -> None:
        m, cfg = self.model, self.cfg
        B = self.batch_size
        tokens = [m.proprio_in(self._proprio)[:, None], m.prev_action_in(self._prev)[:, None]]
        if with_images:
            patches = m.encode_images(self._images[:, None])  # (B, 1, K, P, E)
            patches = patches.to(m.patch_pos.dtype) + m.patch_pos
            img = m.image_in(m.pool_patches(patches))  # (B, 1, K, Q, D)
            tokens.append(img.flatten(1, 3))
        h = torch.cat(tokens, dim=1)  # (B, n, D)
        n = h.shape[1]
        slots = (self.ptr + torch.arange(n, device=self.device)) % self.capacity
        self.slot_pos.index_copy_(0, slots, self._pos.expand(n))
        self.ptr.add_(n)
        cos, sin = self._rope(n)
        mask = self._window_mask()
        K, Q = cfg.n_cameras, cfg.n_pool_queries
        for i, block in enumerate(m.blocks):
            h = self._obs_layer(block.obs, h, cos, sin, self.k_cache[i], self.v_cache[i], slots, mask)
            if not block.obs.has_output:
                break
            if with_images and i in cfg.xattn_after:
                img = m.perceiver(cfg.xattn_after.index(i), h[:, 2:].reshape(B, 1, K, Q, -1), patches)
                h = torch.cat((h[:, :2], img.reshape(B, K * Q, -1)), dim=1)

    def _act(self) -> None:
        cfg = self.cfg
        c = cfg.chunk_size
        cos, sin = self._rope(c)
        obs_mask = self._window_mask()
        mask = torch.cat((obs_mask, torch.ones(1, 1, 1, c, dtype=torch.bool, device=self.device)), dim=-1)
        x = self._noise
        dt = 1.0 / cfg.n_euler_steps
        # the flow-time embeddings of all steps in one batch (they depend on t only): (B, n_steps, c, D)
        flow_emb = self.model.flow_embed(self._flow_t.expand(self.batch_size, -1))
        for step in range(cfg.n_euler_steps):
            x = self._euler_step(
                self.model, x, flow_emb[:, step], dt, cos, sin, self.k_cache, self.v_cache, mask
            )
        self._actions.copy_(x[:, : cfg.execute_steps])

    def _capture(self) -> None:
        """Warm up each program on a side stream (compiling, where compiled), then capture it as a CUDA graph."""
        programs = self._programs()
        stream = torch.cuda.Stream()
        stream.wait_stream(torch.cuda.current_stream())
        with torch.no_grad(), torch.cuda.stream(stream):
            for name in ("observe_images", "observe", "act"):
                for _ in range(2):
                    with self._autocast():
                        programs[name]()
        torch.cuda.current_stream().wait_stream(stream)
        torch.cuda.synchronize()
        pool = None
        for name in ("observe_images", "observe", "act"):
            g = torch.cuda.CUDAGraph()
            with torch.no_grad(), torch.cuda.graph(g, pool=pool), self._autocast():
                programs[name]()
            pool = g.pool()
            self._graphs[name] = g
        torch.cuda.synchronize()
        self.reset()
