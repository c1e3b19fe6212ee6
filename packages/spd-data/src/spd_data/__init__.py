"""spd_data: episode formats, resampling, contact cuts, rendering, training format, loader, augmentations.

The package API is what this module re-exports (see README.md). The core (formats, resampling, cuts,
training format, stats, editing) needs only spd-sim, h5py and numpy; the window loader (`PolicyBatches`,
`policy_source`) and the augmentations need the `torch` extra, the Warp render path the `render` extra,
the LeRobot export the `lerobot` extra. Those are imported on first use, so `import spd_data` never imports
torch; without the extra, first use raises `MissingDependencyError` naming it.
"""

import os as _os
import sys as _sys

if "mujoco" not in _sys.modules and not _os.environ.get("DISPLAY"):
    # headless: MuJoCo picks its OpenGL platform when first imported; EGL renders without a display
    _os.environ.setdefault("MUJOCO_GL", "egl")

from spd_data._contact_cuts import ContactCutConfig as ContactCutConfig
from spd_data._contact_cuts import kept_spans as kept_spans
from spd_data._edit import delete_episodes as delete_episodes
from spd_data._edit import main as edit_command
from spd_data._edit import merge_datasets as merge_datasets
from spd_data._edit import split_episode as split_episode
from spd_data._errors import DatasetError as DatasetError
from spd_data._errors import EpisodeFormatError as EpisodeFormatError
from spd_data._errors import IncompleteEpisodeError as IncompleteEpisodeError
from spd_data._errors import InvalidConfigError as InvalidConfigError
from spd_data._errors import MissingDependencyError as MissingDependencyError
from spd_data._errors import MissingStreamError as MissingStreamError
from spd_data._errors import RenderError as RenderError
from spd_data._errors import ReplayMismatchError as ReplayMismatchError
from spd_data._errors import SchemaVersionError as SchemaVersionError
from spd_data._errors import SpdDataError as SpdDataError
from spd_data._lerobot_export import export_lerobot as export_lerobot
from spd_data._lerobot_export import import_lerobot as import_lerobot
from spd_data._lerobot_export import main as export_command
from spd_data._mirror import mirror_replay_error as mirror_replay_error
from spd_data._mirror import mirror_robot_qpos as mirror_robot_qpos
from spd_data._real_episode import RealEpisode as RealEpisode
from spd_data._real_episode import RealEpisodeWriter as RealEpisodeWriter
from spd_data._real_episode import RealStream as RealStream
from spd_data._real_episode import read_real_episode as read_real_episode
from spd_data._real_episode import read_real_stream as read_real_stream
from spd_data._render import CpuRenderer as CpuRenderer
from spd_data._render import InstanceMap as InstanceMap
from spd_data._render import RenderConfig as RenderConfig
from spd_data._render import WarpBatchRenderer as WarpBatchRenderer
from spd_data._render import instance_map as instance_map
from spd_data._render import render_dataset as render_dataset
from spd_data._render import render_dataset_sharded as render_dataset_sharded
from spd_data._render import render_model as render_model
from spd_data._resample import GridEpisode as GridEpisode
from spd_data._resample import grid_real_episode as grid_real_episode
from spd_data._resample import grid_sim_episode as grid_sim_episode
from spd_data._resample import resample as resample
from spd_data._resample import training_grid as training_grid
from spd_data._schema import EVENT_KINDS as EVENT_KINDS
from spd_data._schema import REAL_SCHEMA as REAL_SCHEMA
from spd_data._schema import REAL_SCHEMA_VERSION as REAL_SCHEMA_VERSION
from spd_data._schema import REAL_STREAMS as REAL_STREAMS
from spd_data._schema import SIM_SCHEMA as SIM_SCHEMA
from spd_data._schema import SIM_SCHEMA_VERSION as SIM_SCHEMA_VERSION
from spd_data._sim_episode import STATE_SPEC as STATE_SPEC
from spd_data._sim_episode import OperatorEvent as OperatorEvent
from spd_data._sim_episode import ReplayReport as ReplayReport
from spd_data._sim_episode import SimEpisode as SimEpisode
from spd_data._sim_episode import SimEpisodeWriter as SimEpisodeWriter
from spd_data._sim_episode import SimEpisodeWriterConfig as SimEpisodeWriterConfig
from spd_data._sim_episode import read_sim_episode as read_sim_episode
from spd_data._sim_episode import replay_sim_episode as replay_sim_episode
from spd_data._sim_episode import software_versions as software_versions
from spd_data._stats import NormStats as NormStats
from spd_data._stats import dataset_table as dataset_table
from spd_data._stats import format_table as format_table
from spd_data._stats import loader_norm_stats as loader_norm_stats
from spd_data._stats import main as stats_command
from spd_data._training_format import TrainingFormatConfig as TrainingFormatConfig
from spd_data._training_format import build_training_dataset as build_training_dataset
from spd_data._training_format import read_index as read_index
from spd_data._training_format import rebuild_index as rebuild_index
from spd_data._training_format import task_scene_model as task_scene_model
from spd_data._validate import EpisodeSummary as EpisodeSummary
from spd_data._validate import InvalidEpisode as InvalidEpisode
from spd_data._validate import find_episodes as find_episodes
from spd_data._validate import scan_episodes as scan_episodes
from spd_data._validate import validate_episode as validate_episode

__version__ = "0.1.0"

_TORCH_NAMES = {
    "PolicyBatches": "_loader",
    "policy_source": "_loader",
    "augment_batch": "_augment",
    "preview_augmentations": "_augment_preview",
}
"""Names that need the `torch` extra -> their private module, imported on first use."""


def __getattr__(name: str):
    if name in _TORCH_NAMES:
        import importlib

        # MissingDependencyError names the extra when torch is absent
        return getattr(importlib.import_module(f"spd_data.{_TORCH_NAMES[name]}"), name)
    raise AttributeError(f"module 'spd_data' has no attribute {name!r}")


def run_bench(argv: list[str] | None = None) -> dict:
    """`spd bench data`: loader, render, augmentation and format figures; argv as the command's options, returns one JSON-able dict (keys name figure and unit)."""
    from spd_data._bench import run

    return run(list(argv or []))


__all__ = [
    "EVENT_KINDS",
    "REAL_SCHEMA",
    "REAL_SCHEMA_VERSION",
    "REAL_STREAMS",
    "SIM_SCHEMA",
    "SIM_SCHEMA_VERSION",
    "STATE_SPEC",
    "ContactCutConfig",
    "CpuRenderer",
    "DatasetError",
    "EpisodeFormatError",
    "EpisodeSummary",
    "GridEpisode",
    "IncompleteEpisodeError",
    "InstanceMap",
    "InvalidConfigError",
    "InvalidEpisode",
    "MissingDependencyError",
    "MissingStreamError",
    "NormStats",
    "OperatorEvent",
    "PolicyBatches",
    "RealEpisode",
    "RealEpisodeWriter",
    "RealStream",
    "RenderConfig",
    "RenderError",
    "ReplayMismatchError",
    "ReplayReport",
    "SchemaVersionError",
    "SimEpisode",
    "SimEpisodeWriter",
    "SimEpisodeWriterConfig",
    "SpdDataError",
    "TrainingFormatConfig",
    "WarpBatchRenderer",
    "augment_batch",
    "build_training_dataset",
    "dataset_table",
    "delete_episodes",
    "edit_command",
    "export_command",
    "export_lerobot",
    "find_episodes",
    "format_table",
    "grid_real_episode",
    "grid_sim_episode",
    "import_lerobot",
    "instance_map",
    "kept_spans",
    "loader_norm_stats",
    "merge_datasets",
    "mirror_replay_error",
    "mirror_robot_qpos",
    "policy_source",
    "preview_augmentations",
    "read_index",
    "read_real_episode",
    "read_real_stream",
    "read_sim_episode",
    "rebuild_index",
    "render_dataset",
    "render_dataset_sharded",
    "render_model",
    "replay_sim_episode",
    "resample",
    "run_bench",
    "scan_episodes",
    "software_versions",
    "split_episode",
    "stats_command",
    "task_scene_model",
    "training_grid",
    "validate_episode",
]
