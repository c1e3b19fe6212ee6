"""A trained policy as a 30 Hz controller in joint units (belongs in spd-policy, next to the InferenceEngine).

`PolicyRuntime.load(checkpoint)` reads a checkpoint folder (spd-policy's `config.json` + EMA weights) and the
run's `norm_stats.json` (written by `spd train --dataset`), and wraps spd-policy's rolling-KV-cache
`InferenceEngine`: `step(q_rad, prev_action_rad, t_s, images)` normalises, steps the engine and returns the
next `execute_steps` actions in radians on image ticks (every 8th step), else None.

    runtime = PolicyRuntime.load("runs/demo/policy")
    runtime.reset()
    actions = runtime.step(q_rad (56,), prev_action_rad (56,), t_s, images (K, 168, 224, 3) uint8 or None)
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np


def _run_dir_of(step_folder: Path) -> Path:
    return step_folder.parent.parent if step_folder.parent.name == "checkpoints" else step_folder


@dataclasses.dataclass
class NormArrays:
    proprio_mean: np.ndarray
    proprio_std: np.ndarray
    actions_mean: np.ndarray
    actions_std: np.ndarray


class PolicyRuntime:
    """One robot's policy session: model + engine + normalisation; not thread-safe (one per connection)."""

    def __init__(self, model, norm: NormArrays, *, checkpoint: str = "", device: str = "cpu", seed: int = 0):
        import torch

        from spd_policy.inference import InferenceEngine

        self.model = model.to(device).eval()
        self.cfg = model.cfg
        self.norm = norm
        self.device = torch.device(device)
        self.checkpoint = checkpoint
        self.engine = InferenceEngine(self.model, batch_size=1)
        self._gen = torch.Generator(device="cpu").manual_seed(seed)
        self.steps = 0

    @classmethod
    def load(
        cls,
        checkpoint: str | Path,
        *,
        device: str = "cpu",
        norm_stats: str | Path | None = None,
        seed: int = 0,
    ):
        from spd_policy.checkpoint import load_model_weights, resolve_checkpoint
        from spd_policy.model import Policy, PolicyConfig

        folder = resolve_checkpoint(checkpoint)
        cfg = json.loads((folder / "config.json").read_text())
        model_cfg = PolicyConfig.from_dict(cfg["train"]["model"])
        model = Policy(model_cfg)
        load_model_weights(model, folder, which="ema")
        stats_path = Path(norm_stats) if norm_stats else _run_dir_of(folder) / "norm_stats.json"
        if not stats_path.is_file():
            raise FileNotFoundError(
                f"{stats_path}: no normalisation statistics for this policy (train it with "
                "`spd train --dataset`, which writes them, or pass --norm-stats DATASET/stats.json)"
            )
        return cls(model, load_norm(stats_path), checkpoint=str(folder), device=device, seed=seed)

    # ---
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
            "units": "radians, spd_sim.joints order (left arm 6, left hand 22, right arm 6, right hand 22)",
        }

    def reset(self) -> None:
        self.engine.reset()
        self.steps = 0

    def is_image_step(self) -> bool:
        """Whether the next `step` must carry images (every `image_every_steps`-th step from the reset)."""
        return self.steps % self.cfg.image_every_steps == 0

    def step(
        self,
        q_rad: np.ndarray,
        prev_action_rad: np.ndarray,
        t_s: float,
        images: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """One 30 Hz step; images (K, H, W, 3) uint8 on image steps. Returns (execute_steps, 56) [rad] or None."""
        import torch

        n = self.norm
        if self.is_image_step() and images is None:
            raise ValueError(f"step {self.steps} is an image step: camera images (K, H, W, 3) are required")
        if not self.is_image_step():
            images = None
        proprio = torch.as_tensor(
            ((np.asarray(q_rad) - n.proprio_mean) / n.proprio_std)[None], dtype=torch.float32
        )
        prev = torch.as_tensor(
            ((np.asarray(prev_action_rad) - n.actions_mean) / n.actions_std)[None], dtype=torch.float32
        )
        img = None
        if images is not None:
            img = np.array(images, dtype=np.uint8)  # a copy: arrays off the wire are read-only
            h, w = self.cfg.image_hw
            if img.shape != (self.cfg.n_cameras, h, w, 3):
                raise ValueError(f"images must be ({self.cfg.n_cameras}, {h}, {w}, 3) uint8, got {img.shape}")
            img = torch.as_tensor(img).permute(0, 3, 1, 2)[None].contiguous()
        noise = torch.randn(1, self.cfg.chunk_size, self.cfg.action_dim, generator=self._gen)
        dev = self.device
        out = self.engine.step(
            proprio.to(dev),
            prev.to(dev),
            float(t_s),
            None if img is None else img.to(dev),
            noise=noise.to(dev),
        )
        self.steps += 1
        if out is None:
            return None
        a = out[0].float().cpu().numpy().astype(np.float64)
        return a * n.actions_std + n.actions_mean


def load_norm(path: str | Path) -> NormArrays:
    from spd_data.stats import NormStats

    s = NormStats.from_json(json.loads(Path(path).read_text())).symmetrized()
    return NormArrays(s.proprio_mean, s.proprio_std, s.actions_mean, s.actions_std)
