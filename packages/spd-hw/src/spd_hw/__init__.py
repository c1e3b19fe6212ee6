"""spd_hw: the real-robot teleop stack (see README.md). The package API is what this module re-exports."""

import os as _os

# Sim cameras render headless. MuJoCo picks its GL backend when it is first imported, so the default must
# be in place before anything imports mujoco; an explicit MUJOCO_GL wins.
_os.environ.setdefault("MUJOCO_GL", "egl")

from spd_hw import _messages as messages
from spd_hw import _node_settings as node_settings
from spd_hw import _wire as wire
from spd_hw._arm_node import ArmController as ArmController
from spd_hw._command_source import CommandSource as CommandSource
from spd_hw._dm_driver import DmArmDriver as DmArmDriver
from spd_hw._dm_driver import DriverConfig as DriverConfig
from spd_hw._dm_motor import MOTOR_MODELS as MOTOR_MODELS
from spd_hw._dm_motor import YAM_PRO_MOTORS as YAM_PRO_MOTORS
from spd_hw._dm_motor import MotorSpec as MotorSpec
from spd_hw._dm_motor import MotorStatus as MotorStatus
from spd_hw._emulator import DmMotorEmulator as DmMotorEmulator
from spd_hw._emulator import EmulatorConfig as EmulatorConfig
from spd_hw._errors import BackendUnavailable as BackendUnavailable
from spd_hw._errors import CanBusError as CanBusError
from spd_hw._errors import ConfigError as ConfigError
from spd_hw._errors import MalformedMessage as MalformedMessage
from spd_hw._errors import MotorFault as MotorFault
from spd_hw._errors import RecorderError as RecorderError
from spd_hw._errors import SpdHwError as SpdHwError
from spd_hw._errors import UnknownNameError as UnknownNameError
from spd_hw._follower import ArmFollower as ArmFollower
from spd_hw._follower import FollowerConfig as FollowerConfig
from spd_hw._follower_actuation import FollowerActuation as FollowerActuation
from spd_hw._follower_actuation import FollowerActuationConfig as FollowerActuationConfig
from spd_hw._glove import calibrate_with_gloves as calibrate_with_gloves
from spd_hw._launcher import GraphConfig as GraphConfig
from spd_hw._launcher import Launcher as Launcher
from spd_hw._launcher import ProcessSpec as ProcessSpec
from spd_hw._messages import ArmState as ArmState
from spd_hw._messages import CameraFrame as CameraFrame
from spd_hw._messages import HandState as HandState
from spd_hw._messages import JointCommand as JointCommand
from spd_hw._messages import Safety as Safety
from spd_hw._node import Node as Node
from spd_hw._node import Subscription as Subscription
from spd_hw._rate_loop import LoopStats as LoopStats
from spd_hw._rate_loop import RateLoop as RateLoop
from spd_hw._recorder import EPISODE_STREAMS as EPISODE_STREAMS
from spd_hw._recorder import StreamRecorder as StreamRecorder
from spd_hw._recorder import preflight_episode_root as preflight_episode_root
from spd_hw._speed_clamp import JointSpeedClamp as JointSpeedClamp
from spd_hw._station_check import CheckResult as CheckResult
from spd_hw._station_check import station_checks as station_checks
from spd_hw._teleop import SIM_WATCHDOG as SIM_WATCHDOG
from spd_hw._teleop import RobotTeleopConfig as RobotTeleopConfig
from spd_hw._teleop import SimTeleopConfig as SimTeleopConfig
from spd_hw._teleop import Station as Station
from spd_hw._teleop import TeleopReport as TeleopReport
from spd_hw._teleop import build_graph as build_graph
from spd_hw._teleop import build_robot_graph as build_robot_graph
from spd_hw._teleop import read_node_stats as read_node_stats
from spd_hw._teleop import robot_station as robot_station
from spd_hw._teleop import run_sim_teleop as run_sim_teleop
from spd_hw._teleop import sim_station as sim_station
from spd_hw._teleop import start_sim_teleop as start_sim_teleop
from spd_hw._watchdog import FAULT_CODES as FAULT_CODES
from spd_hw._watchdog import Watchdog as Watchdog
from spd_hw._watchdog import WatchdogConfig as WatchdogConfig

__version__ = "0.1.0"


def run_bench(argv: list[str] | None = None) -> dict:
    """`spd bench hw`: hardware-stack hot paths (wire, CAN, camera capture); argv as the command's options, returns one JSON-able dict (keys name figure and unit)."""
    from spd_hw._bench import run

    return run(list(argv or []))


__all__ = [
    "EPISODE_STREAMS",
    "FAULT_CODES",
    "MOTOR_MODELS",
    "SIM_WATCHDOG",
    "YAM_PRO_MOTORS",
    "ArmController",
    "ArmFollower",
    "ArmState",
    "BackendUnavailable",
    "CameraFrame",
    "CanBusError",
    "CheckResult",
    "CommandSource",
    "ConfigError",
    "DmArmDriver",
    "DmMotorEmulator",
    "DriverConfig",
    "EmulatorConfig",
    "FollowerActuation",
    "FollowerActuationConfig",
    "FollowerConfig",
    "GraphConfig",
    "HandState",
    "JointCommand",
    "JointSpeedClamp",
    "Launcher",
    "LoopStats",
    "MalformedMessage",
    "MotorFault",
    "MotorSpec",
    "MotorStatus",
    "Node",
    "ProcessSpec",
    "RateLoop",
    "RecorderError",
    "RobotTeleopConfig",
    "Safety",
    "SimTeleopConfig",
    "SpdHwError",
    "Station",
    "StreamRecorder",
    "Subscription",
    "TeleopReport",
    "UnknownNameError",
    "Watchdog",
    "WatchdogConfig",
    "__version__",
    "build_graph",
    "build_robot_graph",
    "calibrate_with_gloves",
    "messages",
    "node_settings",
    "preflight_episode_root",
    "read_node_stats",
    "robot_station",
    "run_bench",
    "run_sim_teleop",
    "sim_station",
    "start_sim_teleop",
    "station_checks",
    "wire",
]
