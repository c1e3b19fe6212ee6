"""Recorded randomness: every value a reset draws is logged under a key, so a scene can be rebuilt exactly.

A `Sampler` runs in one of two modes:
- draw: values come from `numpy.random.default_rng(seed)` and are recorded in `sampler.values`;
- replay: values come from a recorded dict (`TaskSample.values`); nothing is drawn.
Scene and task code asks for values by key (`sampler.uniform("brick_03/mass_kg", 0.01, 0.02)`) and never
touches an RNG directly, so replay reproduces the same floats bit for bit, in any process, even if NumPy's
generators change. Values are stored as Python floats/ints/strings (JSON round-trips floats exactly).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from spd_sim._errors import InvalidInputError, InvalidTaskSample

SAMPLE_SCHEMA_VERSION = 1


class Sampler:
    """Draws and records (seed given) or replays (values given) named random values."""

    def __init__(self, seed: int | None = None, values: dict[str, Any] | None = None):
        if (seed is None) == (values is None):
            raise InvalidInputError("give exactly one of seed (draw) or values (replay)")
        self.replaying = values is not None
        self._rng = None if self.replaying else np.random.default_rng(seed)
        self.values: dict[str, Any] = dict(values) if values is not None else {}
        self._used: set[str] = set()

    def _get(self, key: str, draw) -> Any:
        if key in self._used:
            raise KeyError(f"sample key {key!r} drawn twice; keys must be unique")
        self._used.add(key)
        if self.replaying:
            if key not in self.values:
                raise InvalidTaskSample(f"task sample has no value {key!r} (it does not match this task)")
            return self.values[key]
        value = draw()
        self.values[key] = value
        return value

    def uniform(self, key: str, low: float, high: float) -> float:
        return float(self._get(key, lambda: float(self._rng.uniform(low, high))))

    def uniform_vec(self, key: str, low: Sequence[float], high: Sequence[float]) -> np.ndarray:
        vec = self._get(key, lambda: [float(x) for x in self._rng.uniform(low, high)])
        return np.asarray(vec, dtype=np.float64)

    def integer(self, key: str, low: int, high: int) -> int:
        """An integer in [low, high)."""
        return int(self._get(key, lambda: int(self._rng.integers(low, high))))

    def choice(self, key: str, options: Sequence[Any]) -> Any:
        options = list(options)
        value = self._get(key, lambda: options[int(self._rng.integers(len(options)))])
        if value not in options:
            raise InvalidTaskSample(f"sample value {key!r}={value!r} is not one of {options}")
        return value

    def permutation(self, key: str, n: int) -> list[int]:
        perm = self._get(key, lambda: [int(i) for i in self._rng.permutation(n)])
        if sorted(perm) != list(range(n)):
            raise InvalidTaskSample(f"sample value {key!r} is not a permutation of {n}")
        return list(perm)

    def unused_keys(self) -> list[str]:
        """Recorded keys the last build never asked for (a replayed sample with extra values is suspect)."""
        return sorted(set(self.values) - self._used)


@dataclasses.dataclass(frozen=True)
class TaskSample:
    """Everything a reset drew: rebuilds the scene and its initial state exactly (`spd_sim.reconstruct`)."""

    task: str
    scene: str
    seed: int
    values: dict[str, Any]
    version: int = SAMPLE_SCHEMA_VERSION
    software: dict[str, str] = dataclasses.field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str | bytes) -> TaskSample:
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as e:
            raise InvalidTaskSample(f"task sample is not valid JSON: {e}") from e
        return cls.from_dict(raw)

    @classmethod
    def from_dict(cls, raw: dict[str, Any]) -> TaskSample:
        if not isinstance(raw, dict):
            raise InvalidTaskSample(f"task sample must be a JSON object, got {type(raw).__name__}")
        fields = {f.name for f in dataclasses.fields(cls)}
        missing = {"task", "scene", "seed", "values"} - set(raw)
        if missing:
            raise InvalidTaskSample(f"task sample lacks fields {sorted(missing)}")
        unknown = set(raw) - fields
        if unknown:
            raise InvalidTaskSample(
                f"task sample has unknown fields {sorted(unknown)}; known: {sorted(fields)}"
            )
        if raw.get("version", SAMPLE_SCHEMA_VERSION) != SAMPLE_SCHEMA_VERSION:
            raise InvalidTaskSample(
                f"task sample version {raw['version']} is not supported (this spd-sim reads version "
                f"{SAMPLE_SCHEMA_VERSION})"
            )
        return cls(**raw)
