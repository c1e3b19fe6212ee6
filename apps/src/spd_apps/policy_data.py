"""Glue between spd-data's window loader and spd-policy's trainer and engine (belongs in spd-data / spd-policy).

* `small_policy_config()`: a CPU-sized policy with the real camera resolution (168 x 224), for `spd demo`
  and `spd train --small` (the library's `PolicyConfig.tiny` uses 24 x 32 images, which the renderer does
  not produce).
* `DatasetBatches`: an endless, deterministic stream of training batches from a training dataset, in the
  mapping `spd_policy.batch.PolicyBatch.from_mapping` reads; windows as long as the model's `seq_steps`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Any


def small_policy_config(**overrides):
    """~0.2M trainable parameters; 28 px patches give a 6 x 8 grid over the full 168 x 224 frame."""
    from spd_policy.model import PolicyConfig
    from spd_policy.vision import VisionConfig

    kw: dict[str, Any] = dict(
        image_hw=(168, 224),
        seq_steps=64,  # 2.1 s windows at 30 Hz (8 image steps)
        attn_window_steps=16,
        vision=VisionConfig(
            patch_size=28, embed_dim=32, depth=2, n_heads=2, crop_hw=(168, 224), layerscale_init=1.0
        ),
        n_layer=4,
        d_model=64,
        n_head=4,
        fourier_dim=32,
        chunk_pos_dim=32,
        n_euler_steps=5,
    )
    kw.update(overrides)
    return PolicyConfig(**kw)


@dataclasses.dataclass
class DatasetBatches:
    """Iterable of batch mappings over `dataset` (a training dataset folder), forever, epoch after epoch."""

    dataset: str
    seq_steps: int
    batch_size: int
    seed: int = 0
    num_workers: int = 0

    def __iter__(self) -> Iterator[dict]:
        from spd_data.loader import LoaderConfig, make_loader

        config = LoaderConfig(
            window_steps=self.seq_steps,
            batch_size=self.batch_size,
            num_workers=self.num_workers,
            seed=self.seed,
            load_masks=False,
        )
        loader = make_loader(self.dataset, config)
        epoch = 0
        while True:
            loader.sampler.set_epoch(epoch)
            yield from loader
            epoch += 1


def norm_stats(dataset: str):
    """The loader's (symmetrised) normalisation statistics of `dataset`, for inference."""
    import json
    from pathlib import Path

    from spd_data.stats import NormStats
    from spd_data.training_format import STATS_JSON

    return NormStats.from_json(json.loads((Path(dataset) / STATS_JSON).read_text())).symmetrized()
