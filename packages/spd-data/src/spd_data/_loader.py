"""Torch Dataset / DataLoader of 256-step windows at 30 Hz, images every 8th step (needs the `torch` extra:
without it, importing this module raises `MissingDependencyError` naming `pip install 'spd-data[torch]'`).

Each sample is one window of `window_steps` grid steps of one training episode; a batch is the mapping
spd-policy's `PolicyBatch.from_mapping` reads (packages/spd-policy/src/spd_policy/_batch.py):

| key                | shape                     | dtype   | meaning |
| ------------------ | ------------------------- | ------- | ------- |
| `proprio`          | (B, T, 56)                | float32 | measured joint positions, normalised |
| `prev_action`      | (B, T, 56)                | float32 | action of step t-1, normalised; 0 at an episode's first step |
| `actions`          | (B, T, 56)                | float32 | action of step t, normalised |
| `timestamps_s`     | (B, T)                    | float32 | seconds since the window's first step |
| `valid`            | (B, T)                    | bool    | False on padding past an episode's end |
| `image_step_index` | (B, S)                    | int64   | s * 8 |
| `images`           | (B, S, K, 3, 168, 224)    | uint8   | RGB, channels first, K cameras in CAMERA_NAMES order |
| `masks`            | (B, S, K, 168, 224)       | int16   | instance ids (0 = background), extra key for augmentations |
| `instance_kinds`   | (B, 256)                  | int8    | kind code of instance id i (see `augment.KIND_CODES`), extra key |
| `has_masks`        | (B,)                      | bool    | the episode has instance masks (sim: True; real: False), extra key |
| `episode_index`, `start_step` | (B,)           | int64   | where the window came from (extra keys) |

T = 256, S = T // 8 = 32. Normalisation: (x - mean) / std with `NormStats` from `stats.json`
(symmetrised by default so that the mirror augmentation commutes with it).

Sampling is deterministic: `WindowSampler(seed, epoch)` draws (episode, start) uniformly over every valid
window start (starts at multiples of the dataset's image stride, so image steps exist), from a numpy
generator seeded with (seed, epoch); the result does not depend on the number of workers. Workers open the
HDF5 files lazily, after the fork. Batches are pinned when a CUDA device is present (`pin_memory=None`).

spd-policy's trainer: `policy_source(train_config, rank, world_size)` is a `--data MODULE:FUNCTION` source
(`spd-policy-train --data spd_data:policy_source --dataset DIR`): `PolicyBatches`, an endless stream
of these batches epoch after epoch, whose `norm_stats` (the statistics it normalised with) the trainer writes
into every checkpoint. When the training config turns augmentations on (`train_config.augment`), the
source loads masks and instance kinds and offers `augment(batch, generator, probabilities)`
(`spd_data._augment.augment_batch`), which the trainer calls on the training device after the copy.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from spd_data._errors import DatasetError, InvalidConfigError, MissingDependencyError

try:
    import torch
    from torch.utils.data import DataLoader, Dataset, Sampler
except ModuleNotFoundError as e:  # the `torch` extra
    raise MissingDependencyError("torch", "torch", "spd-data's window loader") from e

from spd_data._stats import loader_norm_stats
from spd_data._training_format import IMAGE_HW, read_images, read_index
from spd_sim.joints import NUM_JOINTS
from spd_sim.rates import IMAGE_EVERY_STEPS, TRAIN_HZ, WINDOW_STEPS

MAX_INSTANCES = 256


@dataclasses.dataclass(frozen=True)
class LoaderConfig:
    window_steps: int = WINDOW_STEPS
    image_every_steps: int = IMAGE_EVERY_STEPS
    batch_size: int = 8
    num_workers: int = 2
    seed: int = 0
    samples_per_epoch: int | None = None
    """None: one sample per distinct valid window start."""
    load_images: bool = True
    load_masks: bool = True
    symmetric_stats: bool = True
    pin_memory: bool | None = None
    """None: pin when CUDA is available (pinning without an accelerator only costs time)."""
    prefetch_factor: int = 2
    require_rendered: bool = True
    """Refuse episodes whose images are not rendered yet (else their images are zeros)."""


class WindowDataset(Dataset):
    """Map-style dataset: item (episode_index, start_step) -> one window as a dict of numpy arrays."""

    def __init__(self, dataset: str | os.PathLike, config: LoaderConfig = LoaderConfig()):
        self.root = Path(dataset)
        self.config = config
        self.entries, _ = read_index(self.root)
        if not self.entries:
            raise DatasetError(f"{self.root}: the index lists no episodes")
        if config.window_steps % config.image_every_steps:
            raise InvalidConfigError("window_steps must be a multiple of image_every_steps")
        if config.load_images and config.require_rendered:
            unrendered = [e.episode_id for e in self.entries if not e.rendered]
            if unrendered:
                raise DatasetError(
                    f"{self.root}: {len(unrendered)} episode(s) not rendered yet (e.g. {unrendered[:3]}); "
                    "run render_dataset or pass load_images=False / require_rendered=False"
                )
        for e in self.entries:
            if config.image_every_steps % e.image_stride:
                raise DatasetError(
                    f"{self.root / e.file}: images stored every {e.image_stride} steps cannot serve every "
                    f"{config.image_every_steps}"
                )
        self.stats = loader_norm_stats(self.root, symmetric=config.symmetric_stats)
        self._files: dict[int, h5py.File] = {}
        self._pid = os.getpid()

    def starts(self, i: int) -> np.ndarray:
        """Valid window starts of episode i: multiples of its image stride with >= 1 step left."""
        e = self.entries[i]
        last = max(e.n_steps - self.config.window_steps, 0)
        return np.arange(0, last + 1, e.image_stride)

    def _file(self, i: int) -> h5py.File:
        if os.getpid() != self._pid:  # forked into a worker: never share HDF5 handles across processes
            self._files, self._pid = {}, os.getpid()
        f = self._files.get(i)
        if f is None:
            f = self._files[i] = h5py.File(self.root / self.entries[i].file, "r")
        return f

    def __len__(self) -> int:
        return sum(len(self.starts(i)) for i in range(len(self.entries)))

    def __getitem__(self, item: tuple[int, int]) -> dict[str, Any]:
        i, start = item
        c, e, st = self.config, self.entries[i], self.stats
        f = self._file(i)
        T, S = c.window_steps, c.window_steps // c.image_every_steps
        stop = min(start + T, e.n_steps)
        n = stop - start
        proprio = np.zeros((T, NUM_JOINTS), np.float32)
        actions = np.zeros((T, NUM_JOINTS), np.float32)
        prev = np.zeros((T, NUM_JOINTS), np.float32)
        a0 = max(start - 1, 0)
        raw_actions = f["actions"][a0:stop]
        raw_proprio = f["proprio"][start:stop]
        proprio[:n] = (raw_proprio - st.proprio_mean) / st.proprio_std
        norm_actions = (raw_actions - st.actions_mean) / st.actions_std
        actions[:n] = norm_actions[start - a0 :]
        if start > 0:
            prev[:n] = norm_actions[:n]
        else:
            prev[1:n] = norm_actions[: n - 1]
        t_ns = f["t_ns"][start:stop]
        ts = np.zeros(T, np.float32)
        ts[:n] = (t_ns - t_ns[0]) * 1e-9
        if n < T:  # padding continues the clock so timestamps stay monotonic
            ts[n:] = ts[n - 1] + np.arange(1, T - n + 1) / TRAIN_HZ
        valid = np.zeros(T, bool)
        valid[:n] = True
        out: dict[str, Any] = {
            "proprio": proprio,
            "prev_action": prev,
            "actions": actions,
            "timestamps_s": ts,
            "valid": valid,
            "image_step_index": np.arange(S, dtype=np.int64) * c.image_every_steps,
            "episode_index": np.int64(i),
            "start_step": np.int64(start),
        }
        if c.load_images or c.load_masks:
            steps = start + np.arange(S) * c.image_every_steps
            have = steps < e.n_steps
            rows = steps[have] // e.image_stride
            K = f["images"].shape[1]
            h, w = (int(x) for x in f["images"].attrs.get("hw", IMAGE_HW))
            if c.load_images:
                img = np.zeros((S, K, 3, h, w), np.uint8)
                for s, r in enumerate(rows):
                    img[s] = read_images(f, r).transpose(0, 3, 1, 2)
                out["images"] = img
            if c.load_masks:
                m = np.zeros((S, K, h, w), np.int16)
                if "masks" in f:
                    for s, r in enumerate(rows):
                        m[s] = f["masks"][r]
                out["masks"] = m
                kinds = np.zeros(MAX_INSTANCES, np.int8)
                from spd_data._augment import KIND_CODES

                inst = json.loads(f.attrs["instances_json"])
                for j, k in enumerate(inst["kinds"][:MAX_INSTANCES]):
                    kinds[j] = KIND_CODES[k]
                out["instance_kinds"] = kinds
                out["has_masks"] = np.bool_("masks" in f)
        return out


class WindowSampler(Sampler):
    """Deterministic (episode, start) draws: uniform over valid starts, seeded by (seed, epoch)."""

    def __init__(self, dataset: WindowDataset, seed: int = 0, num_samples: int | None = None):
        self.dataset = dataset
        self.seed = seed
        self.epoch = 0
        self._starts = [dataset.starts(i) for i in range(len(dataset.entries))]
        self._counts = np.array([len(s) for s in self._starts])
        self.num_samples = int(num_samples if num_samples is not None else self._counts.sum())

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.num_samples

    def draws(self) -> list[tuple[int, int]]:
        rng = np.random.default_rng([self.seed, self.epoch])
        flat = rng.integers(0, self._counts.sum(), self.num_samples)
        offsets = np.concatenate([[0], np.cumsum(self._counts)])
        ep = np.searchsorted(offsets, flat, side="right") - 1
        return [(int(i), int(self._starts[i][k - offsets[i]])) for i, k in zip(ep, flat)]

    def __iter__(self):
        return iter(self.draws())


def make_loader(dataset: str | os.PathLike, config: LoaderConfig = LoaderConfig()) -> DataLoader:
    """DataLoader of window batches (see the module docstring for the mapping); `loader.sampler.set_epoch`."""
    ds = WindowDataset(dataset, config)
    sampler = WindowSampler(ds, config.seed, config.samples_per_epoch)
    pin = torch.cuda.is_available() if config.pin_memory is None else config.pin_memory
    return DataLoader(
        ds,
        batch_size=config.batch_size,
        sampler=sampler,
        num_workers=config.num_workers,
        pin_memory=pin,
        drop_last=False,
        persistent_workers=config.num_workers > 0,
        prefetch_factor=config.prefetch_factor if config.num_workers > 0 else None,
        multiprocessing_context="fork" if config.num_workers > 0 else None,
    )


@dataclasses.dataclass
class PolicyBatches:
    """Batch mappings of `dataset` forever, epoch after epoch (`sampler.set_epoch`): spd-policy's training data.

    `norm_stats` (JSON mapping, `NormStats.to_json`) is what the batches were normalised with; spd-policy's
    trainer stores it in its checkpoints.
    """

    dataset: str
    window_steps: int
    batch_size: int
    seed: int = 0
    num_workers: int = 0
    image_every_steps: int = IMAGE_EVERY_STEPS
    load_masks: bool = False
    """Instance masks and kinds in every batch (needed by the tint and background augmentations)."""
    augment_probabilities: dict[str, float] | None = None
    """{"tint": p, "background": p, "mirror": p}, what `policy_source` read from the training config's
    `augment`; None: the trainer gets no `augment` hook from this source (augmentations off)."""

    def __post_init__(self) -> None:
        self._stats = loader_norm_stats(self.dataset)  # fails early on a folder that is not a dataset
        if self.augment_probabilities is not None:
            self.load_masks = True

    def augment(
        self, batch: dict[str, Any], generator: Any, probabilities: dict[str, float] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """The training augmentations on a batch already on the training device: `augment_batch` with this
        source's probabilities (or `probabilities`). Returns (batch, per-augmentation sample counts)."""
        from spd_data._augment import augment_batch

        probs = self.augment_probabilities if probabilities is None else probabilities
        return augment_batch(batch, generator, probs or {})

    @property
    def norm_stats(self) -> dict[str, Any]:
        return self._stats.to_json()

    def loader_config(self) -> LoaderConfig:
        return LoaderConfig(
            window_steps=self.window_steps,
            image_every_steps=self.image_every_steps,
            batch_size=self.batch_size,
            num_workers=self.num_workers,
            seed=self.seed,
            load_masks=self.load_masks,
        )

    def __iter__(self):
        loader = make_loader(self.dataset, self.loader_config())
        epoch = 0
        while True:
            loader.sampler.set_epoch(epoch)
            yield from loader
            epoch += 1


RANK_SEED_STRIDE = 1_000_003
"""Rank r of a distributed run samples with seed `seed + r * RANK_SEED_STRIDE` (rank 0: the run's seed)."""


def policy_source(
    train_config: Any, rank: int = 0, world_size: int = 1, *, num_workers: int = 2
) -> PolicyBatches:
    """spd-policy's `--data` hook: windows of `train_config.dataset` as long as the model's `seq_steps`.

    Reads `train_config.dataset`, `.batch_size` (global: each of `world_size` ranks gets its share), `.seed`,
    `.model.seq_steps` / `.model.image_every_steps` and, if present, `.augment` (`enabled`, `p_tint`,
    `p_background`, `p_mirror`) (spd-policy's `TrainConfig`, not imported here).
    """
    dataset = getattr(train_config, "dataset", None)
    if not dataset:
        raise InvalidConfigError(
            "spd_data:policy_source reads the dataset folder from the training config: give --dataset DIR"
        )
    if not 0 <= rank < world_size:
        raise InvalidConfigError(f"rank {rank} is not in 0..{world_size - 1}")
    return PolicyBatches(
        str(dataset),
        window_steps=train_config.model.seq_steps,
        batch_size=max(1, train_config.batch_size // world_size),
        seed=train_config.seed + rank * RANK_SEED_STRIDE,
        num_workers=num_workers,
        image_every_steps=train_config.model.image_every_steps,
        augment_probabilities=augment_probabilities(getattr(train_config, "augment", None)),
    )


def augment_probabilities(augment_config: Any) -> dict[str, float] | None:
    """{"tint": p, "background": p, "mirror": p} of a training config's `augment` (attributes `enabled`,
    `p_tint`, `p_background`, `p_mirror`); None when it is None or not enabled."""
    if augment_config is None or not getattr(augment_config, "enabled", False):
        return None
    from spd_data._augment import AUGMENTATIONS

    return {name: float(getattr(augment_config, f"p_{name}")) for name in AUGMENTATIONS}
