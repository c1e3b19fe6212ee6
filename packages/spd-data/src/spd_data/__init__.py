"""spd_data: episode formats, resampling, contact cuts, rendering, training format, loader, augmentations.

The package API is what this module re-exports (see README.md). The core (formats, resampling, cuts,
training format, stats, editing) needs only spd-sim, h5py and numpy; `loader` and `augment` need the
`torch` extra, the Warp render path the `render` extra, `lerobot_export` the `lerobot` extra. Those are
imported on first use, so `import spd_data` never imports torch.
"""

import os as _os
import sys as _sys

if "mujoco" not in _sys.modules and not _os.environ.get("DISPLAY"):
    # headless: MuJoCo picks its OpenGL platform when first imported; EGL renders without a display
    _os.environ.setdefault("MUJOCO_GL", "egl")

from spd_data.errors import DatasetError as DatasetError
from spd_data.errors import EpisodeFormatError as EpisodeFormatError
from spd_data.errors import IncompleteEpisodeError as IncompleteEpisodeError
from spd_data.errors import InvalidConfigError as InvalidConfigError
from spd_data.errors import MissingDependencyError as MissingDependencyError
from spd_data.errors import MissingStreamError as MissingStreamError
from spd_data.errors import RenderError as RenderError
from spd_data.errors import ReplayMismatchError as ReplayMismatchError
from spd_data.errors import SchemaVersionError as SchemaVersionError
from spd_data.errors import SpdDataError as SpdDataError
from spd_data.real_episode import RealEpisode as RealEpisode
from spd_data.real_episode import RealEpisodeWriter as RealEpisodeWriter
from spd_data.real_episode import RealStream as RealStream
from spd_data.real_episode import read_real_episode as read_real_episode
from spd_data.real_episode import read_real_stream as read_real_stream
from spd_data.schema import EVENT_KINDS as EVENT_KINDS
from spd_data.schema import REAL_SCHEMA as REAL_SCHEMA
from spd_data.schema import REAL_SCHEMA_VERSION as REAL_SCHEMA_VERSION
from spd_data.schema import REAL_STREAMS as REAL_STREAMS
from spd_data.schema import SIM_SCHEMA as SIM_SCHEMA
from spd_data.schema import SIM_SCHEMA_VERSION as SIM_SCHEMA_VERSION
from spd_data.sim_episode import OperatorEvent as OperatorEvent
from spd_data.sim_episode import ReplayReport as ReplayReport
from spd_data.sim_episode import SimEpisode as SimEpisode
from spd_data.sim_episode import SimEpisodeWriter as SimEpisodeWriter
from spd_data.sim_episode import SimEpisodeWriterConfig as SimEpisodeWriterConfig
from spd_data.sim_episode import read_sim_episode as read_sim_episode
from spd_data.sim_episode import replay_sim_episode as replay_sim_episode
from spd_data.sim_episode import software_versions as software_versions
from spd_data.validate import EpisodeSummary as EpisodeSummary
from spd_data.validate import InvalidEpisode as InvalidEpisode
from spd_data.validate import find_episodes as find_episodes
from spd_data.validate import scan_episodes as scan_episodes
from spd_data.validate import validate_episode as validate_episode

__version__ = "0.1.0"
