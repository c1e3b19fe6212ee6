"""Shared fixtures: tiny, randomly initialised models (nothing downloads)."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from spd_policy._model import Policy, PolicyConfig
from spd_policy._synthetic import SyntheticTask

# The models here are tiny: one thread avoids oversubscription on a shared 2-core machine (10x faster).
torch.set_num_threads(1)


def make_policy(cfg: PolicyConfig, seed: int = 0) -> Policy:
    """A tiny policy with a non-zero output layer (zero-initialised by default), in eval mode."""
    torch.manual_seed(seed)
    model = Policy(cfg)
    nn.init.normal_(model.action_out.weight, std=0.2)
    return model.eval()


def replay_through_engine(engine, batch, noise) -> dict[int, torch.Tensor]:
    """Step `engine` through batch 0's whole window as a robot would (proprio and previous action every
    step, images and chunk noise (B, n_image_steps, chunk, A) on image steps); step t -> the actions it
    returned (steps that returned None are left out)."""
    cfg = engine.model.cfg
    acted = {}
    for t in range(cfg.seq_steps):
        s, image_tick = t // cfg.image_every_steps, t % cfg.image_every_steps == 0
        a = engine.step(
            batch.proprio[:, t],
            batch.prev_action[:, t],
            float(batch.timestamps_s[0, t]),
            images=batch.images[:, s] if image_tick else None,
            noise=noise[:, s] if image_tick else None,
        )
        if a is not None:
            acted[t] = a
    return acted


@pytest.fixture
def tiny_cfg() -> PolicyConfig:
    return PolicyConfig.tiny()


@pytest.fixture
def tiny_model(tiny_cfg) -> Policy:
    return make_policy(tiny_cfg)


@pytest.fixture
def tiny_batch(tiny_cfg):
    return SyntheticTask(tiny_cfg, batch_size=2, seed=1).batch(0)
