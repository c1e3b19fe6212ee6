"""A small synthetic multimodal task, so training runs without spd-data.

Each chunk k (timesteps 8k ... 8k+7) commands `actions = s_k * a_k + 0.3 * tanh(proprio)` on every
joint, where the amplitude a_k in [0.5, 1.5] is shown as the brightness of the "top" camera's frame at
step 8k and the sign s_k = +-1 is a fair coin nobody observes: the action distribution given the
observations has two modes, which a regression head would average to `0.3 * tanh(proprio)` and a
flow-matching head must keep apart. `prev_action[t] = actions[t - 1]` as in real data.
"""

from __future__ import annotations

import dataclasses

import torch

from spd_policy._batch import PolicyBatch
from spd_policy._model import PolicyConfig


@dataclasses.dataclass
class SyntheticTask:
    """Deterministic batches: `batch(step)` depends only on (seed, step, rank)."""

    cfg: PolicyConfig
    batch_size: int
    seed: int = 0
    rank: int = 0
    device: str | torch.device = "cpu"
    amplitude_from_image: bool = True  # False: a_k = 1 (an easier task for smoke tests)

    def batch(self, step: int) -> PolicyBatch:
        cfg, B = self.cfg, self.batch_size
        T, e, A, K = cfg.seq_steps, cfg.image_every_steps, cfg.action_dim, cfg.n_cameras
        S = T // e
        H, W = cfg.image_hw
        g = torch.Generator(device="cpu").manual_seed(self.seed * 1_000_003 + step * 101 + self.rank)
        proprio = torch.randn(B, T, cfg.proprio_dim, generator=g)
        sign = torch.randint(0, 2, (B, S), generator=g).float() * 2 - 1
        if self.amplitude_from_image:
            amp = 0.5 + torch.rand(B, S, generator=g)
        else:
            amp = torch.ones(B, S)
        mode = (sign * amp).repeat_interleave(e, dim=1)  # (B, T)
        actions = mode[..., None] + 0.3 * torch.tanh(proprio[..., :A]) if cfg.proprio_dim >= A else None
        prev_action = torch.cat((torch.zeros(B, 1, A), actions[:, :-1]), dim=1)
        t0 = torch.rand(B, 1, generator=g) * 100.0
        timestamps_s = t0 + torch.arange(T) / cfg.rate_hz
        # pixels are drawn on the target device (0.7 GB per batch of 64 in the published configuration)
        dev = torch.device(self.device)
        g_img = torch.Generator(device=dev).manual_seed(self.seed * 1_000_003 + step * 101 + self.rank)
        images = torch.randint(0, 32, (B, S, K, 3, H, W), generator=g_img, dtype=torch.uint8, device=dev)
        level = ((amp - 0.5) * 200).to(torch.uint8).to(dev)  # brightness 0..200 of the top camera
        images[:, :, 0] += level[:, :, None, None, None]
        b = PolicyBatch(
            proprio=proprio,
            prev_action=prev_action,
            actions=actions,
            timestamps_s=timestamps_s.float(),
            valid=torch.ones(B, T, dtype=torch.bool),
            image_step_index=torch.arange(S) * e,
            images=images,
        )
        return b.to(dev)

    def amplitude(self, batch: PolicyBatch) -> torch.Tensor:
        """(B, S) the amplitude a_k shown in the images of `batch`."""
        if not self.amplitude_from_image:
            return torch.ones(batch.images.shape[:2])
        top = batch.images[:, :, 0].float().flatten(2)  # (B, S, 3HW)
        return 0.5 + (top.min(-1).values.cpu()) / 200.0
