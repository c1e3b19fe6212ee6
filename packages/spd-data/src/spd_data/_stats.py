"""Dataset statistics: normalisation statistics for the loader and the `spd data stats` table.

Normalisation: per joint, mean and standard deviation over every step of every episode, for proprio
and actions separately (`NormStats`). `symmetrized()` averages each joint with its mirror image so that
normalisation commutes with the left/right mirror map (`augment.mirror_batch` relies on it).

The table has the shape of the published one: scene, task, episodes, minutes at 30 Hz, with a total row.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections import defaultdict
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from spd_data._errors import DatasetError
from spd_sim.joints import MIRROR_PERM, MIRROR_SIGN, NUM_JOINTS
from spd_sim.rates import TRAIN_HZ

STD_FLOOR_RAD = 1e-3
"""Smallest std used for normalising (a joint that never moves would otherwise divide by ~0)."""


@dataclasses.dataclass(frozen=True)
class NormStats:
    proprio_mean: np.ndarray
    """(56,) [rad]."""
    proprio_std: np.ndarray
    """(56,) [rad], >= STD_FLOOR_RAD."""
    actions_mean: np.ndarray
    actions_std: np.ndarray
    n_steps: int

    def symmetrized(self) -> NormStats:
        """Stats invariant under the mirror map: mean' = (m + S*m[P]) / 2 and var' from the pooled moments."""

        def sym(mean: np.ndarray, std: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            m2 = MIRROR_SIGN * mean[MIRROR_PERM]
            sq = (std**2 + mean**2 + std[MIRROR_PERM] ** 2 + m2**2) / 2
            m = (mean + m2) / 2
            return m, np.maximum(np.sqrt(np.maximum(sq - m**2, 0.0)), STD_FLOOR_RAD)

        pm, ps = sym(self.proprio_mean, self.proprio_std)
        am, as_ = sym(self.actions_mean, self.actions_std)
        return NormStats(pm, ps, am, as_, self.n_steps)

    def to_json(self) -> dict[str, Any]:
        return {
            "n_steps": self.n_steps,
            **{
                f.name: getattr(self, f.name).tolist()
                for f in dataclasses.fields(self)
                if f.name != "n_steps"
            },
        }

    @classmethod
    def from_json(cls, obj: dict[str, Any]) -> NormStats:
        arr = {k: np.asarray(v, np.float64) for k, v in obj.items() if k != "n_steps"}
        return cls(n_steps=int(obj["n_steps"]), **arr)

    @classmethod
    def identity(cls) -> NormStats:
        z, o = np.zeros(NUM_JOINTS), np.ones(NUM_JOINTS)
        return cls(z, o, z, o, 0)


def compute_norm_stats(dataset: str | os.PathLike, entries: list | None = None) -> NormStats:
    """Mean and std of proprio and actions over every step of the dataset's episodes (float64 sums)."""
    root = Path(dataset)
    files = (
        [root / e.file for e in entries] if entries is not None else sorted((root / "episodes").glob("*.h5"))
    )
    n = 0
    s = {k: np.zeros(NUM_JOINTS) for k in ("proprio", "actions")}
    sq = {k: np.zeros(NUM_JOINTS) for k in ("proprio", "actions")}
    for p in files:
        with h5py.File(p, "r") as f:
            for k in s:
                x = f[k][:].astype(np.float64)
                s[k] += x.sum(0)
                sq[k] += (x**2).sum(0)
            n += f["t_ns"].shape[0]
    if n == 0:
        return NormStats.identity()
    out = {}
    for k in s:
        mean = s[k] / n
        out[k] = (mean, np.maximum(np.sqrt(np.maximum(sq[k] / n - mean**2, 0.0)), STD_FLOOR_RAD))
    return NormStats(out["proprio"][0], out["proprio"][1], out["actions"][0], out["actions"][1], n)


@dataclasses.dataclass(frozen=True)
class StatsRow:
    scene: str
    task: str
    episodes: int
    """Source episodes (a contact-cut source counts once)."""
    minutes: float
    """Minutes of kept data at 30 Hz (steps / 30 / 60)."""


def dataset_table(dataset: str | os.PathLike) -> list[StatsRow]:
    """Per (scene, task): source episode count and minutes at 30 Hz, sorted by scene then task."""
    from spd_data._training_format import read_index

    entries, _ = read_index(dataset)
    steps: dict[tuple[str, str], int] = defaultdict(int)
    sources: dict[tuple[str, str], set[str]] = defaultdict(set)
    for e in entries:
        key = (e.scene or "-", e.task or "-")
        steps[key] += e.n_steps
        sources[key].add(e.source_path)
    return [
        StatsRow(scene, task, len(sources[(scene, task)]), steps[(scene, task)] / TRAIN_HZ / 60)
        for scene, task in sorted(steps)
    ]


def format_table(rows: list[StatsRow]) -> str:
    """The `spd data stats` table: scene | task | episodes | minutes, then a total row."""
    header = ("scene", "task", "episodes", "minutes")
    body = [(r.scene, r.task, str(r.episodes), f"{r.minutes:.1f}") for r in rows]
    total = ("total", "", str(sum(r.episodes for r in rows)), f"{sum(r.minutes for r in rows):.1f}")
    table = [header, *body, total]
    widths = [max(len(row[i]) for row in table) for i in range(4)]

    def fmt(row: tuple[str, ...]) -> str:
        return "  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths)))

    lines = [
        fmt(header),
        "  ".join("-" * w for w in widths),
        *map(fmt, body),
        "  ".join("-" * w for w in widths),
        fmt(total),
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """`spd-data-stats DATASET`: print the table (the `spd data stats` command calls `dataset_table`)."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="spd data stats", description="episodes and minutes per scene and task"
    )
    parser.add_argument("dataset")
    args = parser.parse_args(argv)
    print(format_table(dataset_table(args.dataset)))
    return 0


def loader_norm_stats(path: str | os.PathLike, symmetric: bool = True) -> NormStats:
    """The statistics the loader normalises with: a dataset folder's (or a `stats.json` file's) `NormStats`,
    symmetrised under the mirror map unless `symmetric=False`. Needs no torch (the real robot's policy node
    reads it too)."""
    from spd_data._training_format import STATS_JSON

    path = Path(path)
    file = path / STATS_JSON if path.is_dir() else path
    if not file.is_file():
        raise DatasetError(
            f"{path} is not a training dataset (no {STATS_JSON}); build one with "
            "spd_data.build_training_dataset (`spd data build`)"
        )
    stats = NormStats.from_json(json.loads(file.read_text()))
    return stats.symmetrized() if symmetric else stats
