"""`policy_source`: spd-policy's `--data` hook over the window loader (endless, seeded, with its norm stats)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("torch", reason="policy_source needs the torch extra: spd-data[torch]")

import torch

from spd_data._errors import DatasetError, InvalidConfigError
from spd_data._loader import RANK_SEED_STRIDE, WindowDataset, loader_norm_stats, policy_source


@dataclasses.dataclass
class _Model:
    seq_steps: int = 32
    image_every_steps: int = 8


@dataclasses.dataclass
class _TrainConfig:
    """The fields of spd-policy's TrainConfig that `policy_source` reads (spd-data does not import it)."""

    dataset: str | None
    batch_size: int = 4
    seed: int = 3
    model: _Model = dataclasses.field(default_factory=_Model)


def test_the_source_streams_seeded_batches_and_names_its_norm_stats(real_dataset):
    source = policy_source(_TrainConfig(str(real_dataset)), 0, 1, num_workers=0)
    stats = loader_norm_stats(real_dataset)
    assert source.norm_stats == stats.to_json()
    np.testing.assert_array_equal(
        source.norm_stats["actions_std"], WindowDataset(real_dataset).stats.actions_std
    )
    first = next(iter(source))
    assert tuple(first["proprio"].shape) == (4, 32, 56) and tuple(first["images"].shape)[:3] == (4, 4, 3)
    assert "masks" not in first  # the trainer does not read them
    again = next(iter(policy_source(_TrainConfig(str(real_dataset)), 0, 1, num_workers=0)))
    assert torch.equal(again["proprio"], first["proprio"])  # seeded


def test_ranks_share_the_global_batch_and_draw_different_windows(real_dataset):
    cfg = _TrainConfig(str(real_dataset), batch_size=4)
    r0, r1 = (policy_source(cfg, r, 2, num_workers=0) for r in (0, 1))
    assert (r0.batch_size, r1.batch_size) == (2, 2)
    assert (r0.seed, r1.seed) == (3, 3 + RANK_SEED_STRIDE)
    b0, b1 = next(iter(r0)), next(iter(r1))
    assert not torch.equal(
        b0["start_step"] * 10 + b0["episode_index"], b1["start_step"] * 10 + b1["episode_index"]
    )


def test_a_missing_dataset_is_named(tmp_path):
    with pytest.raises(InvalidConfigError, match="--dataset"):
        policy_source(_TrainConfig(None))
    with pytest.raises(DatasetError, match="not a training dataset"):
        policy_source(_TrainConfig(str(tmp_path)))
