"""The per-joint normalisation a policy was trained with, stored in its checkpoint (`norm_stats.json`).

The model sees joints as (x - mean) / std, per joint, for proprio and actions separately; the statistics
come from the training data (spd-data's loader computes them from a dataset's `stats.json`, symmetrised
under the left/right mirror map). The trainer writes the data source's statistics into every checkpoint
folder, so a checkpoint alone is enough to run the policy in joint units [rad].

JSON layout (spd-data's `NormStats.to_json`; other keys such as `n_steps` are ignored):

    {"proprio_mean": [D floats], "proprio_std": [D], "actions_mean": [D], "actions_std": [D]}   [rad]
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from spd_policy._errors import SpdPolicyError

NORM_STATS_JSON = "norm_stats.json"
"""File name of the normalisation statistics in a checkpoint step folder."""

_FIELDS = ("proprio_mean", "proprio_std", "actions_mean", "actions_std")


@dataclasses.dataclass(frozen=True)
class Normalization:
    """Per-joint affine normalisation: x_norm = (x - mean) / std; every array (D,) float64 [rad]."""

    proprio_mean: np.ndarray
    proprio_std: np.ndarray
    actions_mean: np.ndarray
    actions_std: np.ndarray

    def __post_init__(self) -> None:
        shapes = {f: np.shape(getattr(self, f)) for f in _FIELDS}
        if len(set(shapes.values())) != 1 or len(shapes["proprio_mean"]) != 1:
            raise SpdPolicyError(f"normalisation arrays must all be (D,), got {shapes}")
        for f in ("proprio_std", "actions_std"):
            if not np.all(np.asarray(getattr(self, f)) > 0):
                raise SpdPolicyError(f"normalisation {f} must be > 0 for every joint")

    @property
    def dim(self) -> int:
        return len(self.proprio_mean)

    @classmethod
    def identity(cls, dim: int) -> Normalization:
        """Mean 0, std 1: joints go to the model unchanged (e.g. the synthetic task's)."""
        z, o = np.zeros(dim), np.ones(dim)
        return cls(z, o, z.copy(), o.copy())

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> Normalization:
        missing = [f for f in _FIELDS if f not in obj]
        if missing:
            raise SpdPolicyError(f"normalisation statistics lack {missing}; expected keys {list(_FIELDS)}")
        return cls(**{f: np.asarray(obj[f], np.float64) for f in _FIELDS})

    def to_json(self) -> dict[str, list[float]]:
        return {f: np.asarray(getattr(self, f), np.float64).tolist() for f in _FIELDS}

    @classmethod
    def read(cls, path: str | Path) -> Normalization:
        return cls.from_json(json.loads(Path(path).read_text()))

    def write(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_json()))

    def normalize_proprio(self, q_rad: np.ndarray) -> np.ndarray:
        return (np.asarray(q_rad, np.float64) - self.proprio_mean) / self.proprio_std

    def normalize_actions(self, actions_rad: np.ndarray) -> np.ndarray:
        return (np.asarray(actions_rad, np.float64) - self.actions_mean) / self.actions_std

    def denormalize_actions(self, actions: np.ndarray) -> np.ndarray:
        """Model-space actions (..., D) -> joint targets (..., D) [rad]."""
        return np.asarray(actions, np.float64) * self.actions_std + self.actions_mean

    def equals(self, other: Normalization) -> bool:
        return all(np.array_equal(getattr(self, f), getattr(other, f)) for f in _FIELDS)
