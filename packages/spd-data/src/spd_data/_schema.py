"""The versioned schemas of SPD's episode formats, defined once: names, versions, streams and datasets.

Two formats (see README.md for the full layout):

* `spd.sim_episode` v1: one HDF5 file per sim episode, written by `SimEpisodeWriter` (spd-vr), one row per
  60 Hz control tick.
* `spd.real_episode` v1: one folder per real episode, `<root>/<episode_id>/`, one HDF5 file per stream
  (`<stream>.h5`) with its own `t_ns` and data datasets, `episode.json` metadata and a `COMPLETE` marker
  file written last (`RealEpisodeWriter`, the one writer; spd-hw's recorder node writes through it).

A reader meeting another version looks for a migration in `MIGRATIONS` (schema, from_version) -> function;
without one it raises `SchemaVersionError` naming both versions.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from spd_sim.joints import NUM_ARM_JOINTS, NUM_HAND_JOINTS, NUM_JOINTS
from spd_sim.rates import CAMERA_FPS, CONTROL_HZ, FOLLOWER_HZ

SIM_SCHEMA = "spd.sim_episode"
SIM_SCHEMA_VERSION = 1
REAL_SCHEMA = "spd.real_episode"
REAL_SCHEMA_VERSION = 1
TRAINING_SCHEMA = "spd.training"
TRAINING_SCHEMA_VERSION = 1

COMPLETE_MARKER = "COMPLETE"
"""Name of the real episode's completion marker file (written last, empty)."""
EPISODE_JSON = "episode.json"

EVENT_KINDS: tuple[str, ...] = ("checkpoint", "pause", "resume", "revert", "skip")
"""Operator events recorded in a sim episode. `revert` restores a checkpoint: the next row is a reset row."""

StreamKind = Literal["camera", "arm", "hand", "command"]


@dataclasses.dataclass(frozen=True)
class DatasetSpec:
    """One data dataset of a stream: trailing shape (after the N rows) and dtype; `vlen` for JPEG bytes."""

    tail: tuple[int, ...]
    dtype: str
    required: bool = True
    vlen: bool = False


@dataclasses.dataclass(frozen=True)
class StreamSpec:
    """One stream of a real episode: its kind, nominal rate (the recorded `t_ns` rules) and data datasets."""

    kind: StreamKind
    nominal_rate_hz: float
    datasets: dict[str, DatasetSpec]


def _joint_datasets(n: int) -> dict[str, DatasetSpec]:
    return {
        "q_rad": DatasetSpec((n,), "float64"),
        "dq_rad_s": DatasetSpec((n,), "float64", required=False),
        "tau_nm": DatasetSpec((n,), "float64", required=False),
        "q_target_rad": DatasetSpec((n,), "float64", required=False),
    }


def _arm_datasets(n: int) -> dict[str, DatasetSpec]:
    """An arm's joints plus what its follower reports (spd-hw's `ArmState`): DM motor state codes,
    MOSFET/rotor temperatures [degC], the safety and fault codes, the header time of the last command."""
    return {
        **_joint_datasets(n),
        "motor_state": DatasetSpec((n,), "uint8", required=False),
        "temp_mosfet_c": DatasetSpec((n,), "float32", required=False),
        "temp_rotor_c": DatasetSpec((n,), "float32", required=False),
        "safety": DatasetSpec((), "uint8", required=False),
        "fault": DatasetSpec((), "uint8", required=False),
        "command_t_ns": DatasetSpec((), "int64", required=False),
    }


_CAMERA = {
    "jpeg": DatasetSpec((), "uint8", vlen=True),
    "publish_t_ns": DatasetSpec((), "int64", required=False),
}
"""A camera frame: its JPEG bytes (the row's `t_ns` is the capture time) and when it was published [ns]."""
REAL_STREAMS: dict[str, StreamSpec] = {
    "cam_top": StreamSpec("camera", float(CAMERA_FPS), _CAMERA),
    "cam_left_wrist": StreamSpec("camera", float(CAMERA_FPS), _CAMERA),
    "cam_right_wrist": StreamSpec("camera", float(CAMERA_FPS), _CAMERA),
    "left_arm": StreamSpec("arm", float(FOLLOWER_HZ), _arm_datasets(NUM_ARM_JOINTS)),
    "right_arm": StreamSpec("arm", float(FOLLOWER_HZ), _arm_datasets(NUM_ARM_JOINTS)),
    "left_hand": StreamSpec("hand", float(FOLLOWER_HZ), _joint_datasets(NUM_HAND_JOINTS)),
    "right_hand": StreamSpec("hand", float(FOLLOWER_HZ), _joint_datasets(NUM_HAND_JOINTS)),
    "command": StreamSpec("command", float(CONTROL_HZ), {"command": DatasetSpec((NUM_JOINTS,), "float64")}),
}
"""Every stream of a real episode; all are required (datasets with `required=False` are optional within
their stream). Camera streams are in `CAMERA_NAMES` order."""

CAMERA_STREAMS: dict[str, str] = {
    "top": "cam_top",
    "left_wrist": "cam_left_wrist",
    "right_wrist": "cam_right_wrist",
}
"""spd_sim camera name -> real episode stream name."""

SIM_ROW_DATASETS: tuple[str, ...] = ("t_ns", "command", "state", "warmstart", "contact", "reset")
"""Per-tick datasets of a sim episode (all (N, ...)); `events` is a separate table."""

EVENT_DTYPE = np.dtype([("t_ns", "<i8"), ("tick", "<i8"), ("kind", "S16"), ("detail_json", "S240")])
"""Row type of a sim episode's `events` table (fixed size, so that SWMR appends need no heap)."""

Migration = Callable[[dict[str, Any]], dict[str, Any]]
MIGRATIONS: dict[tuple[str, int], Migration] = {}
"""(schema, from_version) -> function taking and returning the reader's raw field mapping, one version up.

Empty at version 1: the first published versions. Add one entry per version bump next to the bump.
"""


def check_version(path: str, schema: str, found: int, supported: int) -> None:
    """Raise `SchemaVersionError` (naming both versions) unless `found` is `supported` or migrates to it."""
    from spd_data._errors import SchemaVersionError

    if found == supported:
        return
    if found > supported or any((schema, v) not in MIGRATIONS for v in range(found, supported)):
        raise SchemaVersionError(path, schema, found, supported)


def migrate(raw: dict[str, Any], schema: str, found: int, supported: int, path: str) -> dict[str, Any]:
    """Apply migrations from `found` up to `supported`; raise `SchemaVersionError` if one is missing."""
    from spd_data._errors import SchemaVersionError

    version = found
    while version < supported:
        step = MIGRATIONS.get((schema, version))
        if step is None:
            raise SchemaVersionError(path, schema, found, supported)
        raw = step(raw)
        version += 1
    if version != supported:
        raise SchemaVersionError(path, schema, found, supported)
    return raw


JOINT_UNITS = "rad"
"""Unit of every joint position dataset (measured, commanded), written as its `units` attribute."""


def write_joint_attrs(
    dataset: Any, joint_names: tuple[str, ...] | None = None, units: str = JOINT_UNITS
) -> None:
    """Say what a dataset's joint columns are: attrs `units` and `joint_names` (one name per column of
    its last axis; default the 56 in canonical order, `spd_sim.joints.JOINT_NAMES`)."""
    if joint_names is None:
        from spd_sim.joints import JOINT_NAMES

        joint_names = JOINT_NAMES
    width = dataset.shape[-1] if len(dataset.shape) > 1 else None
    if width is not None and width != len(joint_names):
        raise ValueError(f"{dataset.name}: {width} columns but {len(joint_names)} joint names")
    dataset.attrs["units"] = units
    dataset.attrs["joint_names"] = list(joint_names)
