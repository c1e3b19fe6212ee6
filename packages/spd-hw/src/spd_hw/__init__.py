"""spd_hw: the real-robot teleop stack (see README.md). The package API is what this module re-exports."""

import os as _os

# Sim cameras render headless. MuJoCo picks its GL backend when it is first imported, so the default must
# be in place before anything imports mujoco; an explicit MUJOCO_GL wins.
_os.environ.setdefault("MUJOCO_GL", "egl")

from spd_hw import messages as messages
from spd_hw import wire as wire
from spd_hw.errors import BackendUnavailable as BackendUnavailable
from spd_hw.errors import CanBusError as CanBusError
from spd_hw.errors import ConfigError as ConfigError
from spd_hw.errors import MalformedMessage as MalformedMessage
from spd_hw.errors import MotorFault as MotorFault
from spd_hw.errors import RecorderError as RecorderError
from spd_hw.errors import SpdHwError as SpdHwError
from spd_hw.errors import UnknownNameError as UnknownNameError
from spd_hw.launcher import GraphConfig as GraphConfig
from spd_hw.launcher import Launcher as Launcher
from spd_hw.launcher import ProcessSpec as ProcessSpec
from spd_hw.node import Node as Node
from spd_hw.node import Subscription as Subscription
from spd_hw.rate_loop import LoopStats as LoopStats
from spd_hw.rate_loop import RateLoop as RateLoop

__version__ = "0.1.0"
