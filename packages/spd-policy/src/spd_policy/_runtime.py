"""A trained policy as a 30 Hz controller in joint units [rad]: checkpoint + normalisation + engine.

`PolicyRuntime.load(checkpoint)` rebuilds the checkpoint's model (EMA weights, `checkpoint.load_policy`),
reads the normalisation it was trained with (`norm_stats.json` in the step folder) and wraps the
rolling-KV-cache :class:`spd_policy._inference.InferenceEngine` (batch 1). `step` normalises the measured
joints and the previous command, steps the engine and returns the next `execute_steps` actions in radians
on the image steps that start a chunk (every `image_every_steps`-th step since the reset; with
`execute_steps` a multiple of it, every `execute_steps`-th), else None.

    runtime = PolicyRuntime.load("runs/pre")
    runtime.reset()
    actions = runtime.step(q_rad (56,), prev_action_rad (56,), t_s, images (K, 168, 224, 3) uint8 or None)

One runtime is one robot's session (its own KV cache); not thread-safe. `new_session()` gives another
session over the same model (a policy server makes one per connection).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from spd_policy._errors import CheckpointError, InvalidInputError
from spd_policy._inference import InferenceEngine
from spd_policy._model import Policy
from spd_policy._normalization import Normalization

UNITS = "radians, spd_sim.joints order (left arm 6, left hand 22, right arm 6, right hand 22)"


class PolicyRuntime:
    """One robot's policy session: model + engine + normalisation."""

    def __init__(
        self,
        model: Policy,
        norm: Normalization,
        *,
        checkpoint: str = "",
        device: str | torch.device = "cpu",
        seed: int = 0,
    ) -> None:
        if norm.dim != model.cfg.action_dim or model.cfg.proprio_dim != model.cfg.action_dim:
            raise CheckpointError(
                f"normalisation of {norm.dim} joints for a model of proprio {model.cfg.proprio_dim}, "
                f"actions {model.cfg.action_dim}"
            )
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.cfg = model.cfg
        self.norm = norm
        self.checkpoint = checkpoint
        self.seed = seed
        self.engine = InferenceEngine(self.model, batch_size=1)
        self._gen = torch.Generator(device="cpu").manual_seed(seed)
        self.steps = 0

    @classmethod
    def load(
        cls,
        checkpoint: str | Path,
        *,
        device: str | torch.device = "cpu",
        norm: Normalization | None = None,
        seed: int = 0,
    ) -> PolicyRuntime:
        """A run or step folder's EMA policy; `norm` overrides the checkpoint's own `norm_stats.json`."""
        from spd_policy._checkpoint import load_normalization, load_policy, resolve_checkpoint

        folder = resolve_checkpoint(checkpoint)
        if norm is None:
            norm = load_normalization(folder)
        model = load_policy(folder, which="ema", device="cpu")
        return cls(model, norm, checkpoint=str(folder), device=device, seed=seed)

    def new_session(self, seed: int | None = None) -> PolicyRuntime:
        """Another session (fresh KV cache and noise generator) over the same model and normalisation."""
        return PolicyRuntime(
            self.model,
            self.norm,
            checkpoint=self.checkpoint,
            device=self.device,
            seed=self.seed if seed is None else seed,
        )

    def metadata(self) -> dict[str, Any]:
        c = self.cfg
        return {
            "policy": "spd-policy flow-matching transformer",
            "checkpoint": self.checkpoint,
            "action_dim": c.action_dim,
            "proprio_dim": c.proprio_dim,
            "rate_hz": c.rate_hz,
            "image_every_steps": c.image_every_steps,
            "execute_steps": c.execute_steps,
            "cameras": list(c.camera_names),
            "image_hw": list(c.image_hw),
            "units": UNITS,
        }

    def reset(self) -> None:
        self.engine.reset()
        self.steps = 0

    def is_image_step(self) -> bool:
        """Whether the next `step` must carry images (every `image_every_steps`-th step from the reset)."""
        return self.steps % self.cfg.image_every_steps == 0

    @torch.no_grad()
    def step(
        self,
        q_rad: np.ndarray,
        prev_action_rad: np.ndarray,
        t_s: float,
        images: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """One 30 Hz step; images (K, H, W, 3) uint8 on image steps. Returns (execute_steps, D) [rad] or None.

        Images given on a step between image steps are ignored (the model does not take them there).
        """
        c, n, dev = self.cfg, self.norm, self.device
        image_step = self.is_image_step()
        if image_step and images is None:
            raise InvalidInputError(
                f"step {self.steps} is an image step: camera images (K, H, W, 3) are required"
            )
        proprio = torch.as_tensor(n.normalize_proprio(q_rad)[None], dtype=torch.float32)
        prev = torch.as_tensor(n.normalize_actions(prev_action_rad)[None], dtype=torch.float32)
        img = None
        if image_step:
            frames = np.array(images, dtype=np.uint8)  # a copy: arrays off the wire are read-only
            h, w = c.image_hw
            if frames.shape != (c.n_cameras, h, w, 3):
                raise InvalidInputError(
                    f"images must be ({c.n_cameras}, {h}, {w}, 3) uint8, got {frames.shape}"
                )
            img = torch.as_tensor(frames).permute(0, 3, 1, 2)[None].contiguous().to(dev)  # (1, K, 3, H, W)
        noise = torch.randn(1, c.chunk_size, c.action_dim, generator=self._gen)
        out = self.engine.step(proprio.to(dev), prev.to(dev), float(t_s), img, noise=noise.to(dev))
        self.steps += 1
        if out is None:
            return None
        return n.denormalize_actions(out[0].float().cpu().numpy())
