"""Each node kind's settings: a frozen dataclass per kind, parsed and checked when the graph is built.

A `ProcessSpec` of a built-in kind carries one of these; it crosses the process boundary as JSON
(`dataclasses.asdict`, then `parse_settings` on the other side) and pickles as it is. `parse_settings` turns a
plain dict into the kind's dataclass and raises `ConfigError` naming the bad key and the valid ones, or the bad
value and what it should be. Defaults are the values the nodes use when a key is absent.
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from typing import Any, Literal

from spd_hw._errors import ConfigError
from spd_hw._follower import FollowerConfig
from spd_hw._watchdog import WatchdogConfig
from spd_sim import joints
from spd_sim.rates import CAMERA_FPS, CONTROL_HZ, FOLLOWER_HZ

Side = Literal["left", "right"]
LeaderMode = Literal["auto", "retarget", "stream_targets"]


@dataclasses.dataclass(frozen=True)
class ArmSettings:
    """One arm: DM driver + follower + watchdog at `follower.rate_hz` (`spd_hw._arm_node`)."""

    side: Side
    backend: Literal["emulated", "can"] = "can"
    """`emulated`: DM motor emulator on a python-can virtual bus inside the process; `can`: the real bus."""
    can_interface: str = "socketcan"
    can_channel: str | None = None
    """None: can0 for the left arm, can1 for the right."""
    leader: tuple[str, ...] = ("leader",)
    """Publishers of `command` the arm follows (the newest command of any wins)."""
    pedal: str | None = None
    """Publisher of `pedal`: its reset button re-enables the arm after a fault."""
    hand: str | None = None
    """Publisher of this side's `HandState`: the gravity model's hand is posed from it."""
    watchdog: WatchdogConfig = WatchdogConfig()
    follower: FollowerConfig = FollowerConfig()
    sim_control: str | None = None
    """Emulated backend only: publisher of `sim_fault_{side}` (fault injection)."""

    def __post_init__(self) -> None:
        if self.sim_control is not None and self.backend != "emulated":
            raise ConfigError("arm settings: 'sim_control' needs backend 'emulated' (it drives the emulator)")


@dataclasses.dataclass(frozen=True)
class HandSettings:
    """One hand: leader command -> hand backend, `HandState` out (`spd_hw._hand`)."""

    side: Side
    backend: str = "sim"
    """A `spd_hw._hand.HAND_BACKENDS` name (sim, sharpa_sdk)."""
    backend_args: dict = dataclasses.field(default_factory=dict)
    leader: tuple[str, ...] = ("leader",)
    rate_hz: float = FOLLOWER_HZ
    command_timeout_s: float = 0.25
    """A command older than this is stale: the hand holds its last target."""


@dataclasses.dataclass(frozen=True)
class CameraSettings:
    """One camera: frames -> JPEG `cam_<camera>` at `fps` (`spd_hw._camera`)."""

    camera: str
    backend: str = "sim"
    """A `spd_hw._camera.CAMERA_BACKENDS` name (sim, opencv, realsense)."""
    backend_args: dict = dataclasses.field(default_factory=dict)
    """`serial` for RealSense, `device` for OpenCV."""
    fps: float = CAMERA_FPS
    pose_from: dict = dataclasses.field(default_factory=dict)
    """Sim backend: state topic (`left_arm`, `left_hand`, ...) -> its publisher; the render shows that pose."""

    def __post_init__(self) -> None:
        if not 0 < self.fps <= 120:
            raise ConfigError(f"camera settings: 'fps' must be within (0, 120], got {self.fps}")
        valid = {f"{s}_{k}" for s in joints.SIDES for k in ("arm", "hand")}
        for topic in self.pose_from:
            if topic not in valid:
                raise ConfigError(f"camera settings: 'pose_from' key {topic!r}; valid keys: {sorted(valid)}")


@dataclasses.dataclass(frozen=True)
class LeaderSettings:
    """Operator input -> spd-retarget -> 56-D `command` (`spd_hw._leader`)."""

    mode: LeaderMode = "auto"
    operator: str | None = None
    """Publisher of `operator` (`OperatorFrame`: a replay)."""
    webxr: str | None = None
    """Publisher of `wrist_pose` (`WristPoses`); used when there is no `operator`."""
    glove: str | None = None
    pedal: str | None = None
    """Publisher of `pedal`: its clutch button gates the retargeter (webxr input)."""
    input_timeout_s: float = 0.25
    rate_hz: float = CONTROL_HZ
    operator_calibration: str | None = None
    """Path of the operator's finger calibration file (`spd calibrate --operator NAME` writes
    `~/.spd/operators/NAME.json`; spd-retarget's `read_operator_calibration`); None: the nominal map."""

    def __post_init__(self) -> None:
        if self.operator is None and self.webxr is None:
            raise ConfigError("leader settings: give an 'operator' or a 'webxr' publisher")
        if self.operator_calibration is not None:
            from pathlib import Path

            if not Path(self.operator_calibration).is_file():
                raise ConfigError(
                    f"leader settings: operator_calibration {self.operator_calibration!r} is not a file; "
                    "run `spd calibrate --operator NAME` or leave it unset for the nominal map"
                )


@dataclasses.dataclass(frozen=True)
class OperatorReplaySettings:
    """A recorded (or synthetic) operator stream replayed as `operator` (`spd_hw._operator_replay`)."""

    path: str | None = None
    """An `operator.h5`; None: a synthetic stream of `duration_s`."""
    loop: bool = True
    rate_hz: float | None = None
    """None: the stream's own rate."""
    duration_s: float = 60.0

    def __post_init__(self) -> None:
        if self.rate_hz is not None and self.rate_hz <= 0:
            raise ConfigError(f"operator_replay settings: 'rate_hz' must be > 0, got {self.rate_hz}")


@dataclasses.dataclass(frozen=True)
class WebxrSettings:
    """The WebXR wrist-pose server, published as `wrist_pose` (`spd_hw._webxr`)."""

    server: dict = dataclasses.field(default_factory=dict)
    """`spd_hw._webxr.WebXrConfig` fields (host, port, token, pose_timeout_s)."""
    rate_hz: float = CONTROL_HZ


@dataclasses.dataclass(frozen=True)
class PedalSettings:
    """The foot pedal, published as `pedal` (`spd_hw._pedal`)."""

    backend: str = "keyboard"
    """A `spd_hw._pedal.PEDAL_BACKENDS` name."""
    backend_args: dict = dataclasses.field(default_factory=dict)
    rate_hz: float = CONTROL_HZ


@dataclasses.dataclass(frozen=True)
class GloveSettings:
    """The hand-tracking glove, published as `glove` (`spd_hw._glove`)."""

    source: str = "manus"
    """A `spd_hw._glove.GLOVE_SOURCES` name."""
    source_args: dict = dataclasses.field(default_factory=dict)
    rate_hz: float = CONTROL_HZ


@dataclasses.dataclass(frozen=True)
class RecorderSettings:
    """The per-stream episode recorder (`spd_hw._recorder`)."""

    root: str
    """Episode root directory."""
    sources: dict
    """Stream name (a `spd_hw._recorder.EPISODE_STREAMS` key) -> its publisher."""
    auto_start: bool = False
    """Record from the start; else the pedal's record button starts and stops episodes."""
    pedal: str | None = None
    metadata: dict = dataclasses.field(default_factory=dict)
    min_free_bytes: int = 1 << 30
    episode_id: str | None = None
    """The first episode's id (None: a time-stamped one)."""
    rate_hz: float = 100.0


@dataclasses.dataclass(frozen=True)
class HeartbeatSettings:
    """A tick counter on topic `heartbeat` (`spd_hw._heartbeat`; liveness, launcher tests)."""

    rate_hz: float = 60.0
    exit_after_ticks: int | None = None
    exit_code: int = 0
    """The exit status after `exit_after_ticks` ticks."""


NodeSettings = (
    ArmSettings
    | HandSettings
    | CameraSettings
    | LeaderSettings
    | OperatorReplaySettings
    | WebxrSettings
    | PedalSettings
    | GloveSettings
    | RecorderSettings
    | HeartbeatSettings
)


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _describe(hint: Any) -> str:
    if typing.get_origin(hint) is Literal:
        return f"one of {typing.get_args(hint)}"
    if typing.get_origin(hint) is tuple:
        return f"a list of {_describe(typing.get_args(hint)[0])}"
    return getattr(hint, "__name__", None) or str(hint)


def _coerce(where: str, value: Any, hint: Any) -> Any:
    """`value` as type `hint` (JSON lists become tuples, nested dicts dataclasses); ConfigError if it is not."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(where, value, inner)
    if origin is Literal:
        if value in args:
            return value
    elif origin is tuple and args[1:] == (Ellipsis,):
        items = [value] if isinstance(value, str) else value  # one publisher given as a name
        if isinstance(items, (list, tuple)):
            return tuple(_coerce(f"{where}[{i}]", v, args[0]) for i, v in enumerate(items))
    elif dataclasses.is_dataclass(hint):
        if isinstance(value, hint):
            return value
        if isinstance(value, dict):
            return parse_settings(hint, value, where)
    elif hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(value, hint):
        return value
    raise ConfigError(f"{where} = {value!r}: expected {_describe(hint)}")


def parse_settings(cls: type, params: dict | Any, what: str | None = None) -> Any:
    """`params` (a dict, or already a `cls`) as the settings dataclass `cls`, every key and value checked."""
    if isinstance(params, cls):
        return params
    what = what or f"{cls.__name__} settings"
    if not isinstance(params, dict):
        raise ConfigError(f"{what}: expected a dict of settings, got {type(params).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in params:
        if key not in fields:
            raise ConfigError(f"{what}: unknown key {key!r}; valid keys: {', '.join(fields)}")
    missing = [
        n
        for n, f in fields.items()
        if n not in params and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ConfigError(f"{what}: missing key(s) {missing}; valid keys: {', '.join(fields)}")
    hints = _hints(cls)
    try:
        return cls(**{k: _coerce(f"{what}: {k!r}", v, hints[k]) for k, v in params.items()})
    except TypeError as e:  # a nested config's own constructor
        raise ConfigError(f"{what}: {e}") from e


__all__ = [
    "ArmSettings",
    "CameraSettings",
    "GloveSettings",
    "HandSettings",
    "HeartbeatSettings",
    "LeaderSettings",
    "NodeSettings",
    "OperatorReplaySettings",
    "PedalSettings",
    "RecorderSettings",
    "WebxrSettings",
    "parse_settings",
]
