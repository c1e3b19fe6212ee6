"""Errors of spd-hw. All derive from `SpdHwError`; each message names the problem and, where there are
choices, the valid ones."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import TypeVar

T = TypeVar("T")


class SpdHwError(Exception):
    """Root of every error raised by spd_hw."""


class MalformedMessage(SpdHwError, ValueError):
    """A wire message that cannot be decoded. `reason` is a short code counted by `RejectCounter`."""

    def __init__(self, reason: str, detail: str):
        self.reason = reason
        self.detail = detail
        super().__init__(f"malformed message ({reason}): {detail}")


class ConfigError(SpdHwError, ValueError):
    """A configuration value that is out of range or unknown."""


class UnknownNameError(ConfigError, KeyError):
    """A process kind, motor model, backend or stream name that does not exist; lists those that do."""

    def __init__(self, kind: str, name: str, valid: Iterable[str]):
        self.valid = sorted(valid)
        super().__init__(f"unknown {kind} {name!r}; valid {kind}s: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would repr() the message
        return self.args[0]


def lookup(registry: Mapping[str, T], kind: str, name: str) -> T:
    """`registry[name]`, or an `UnknownNameError` listing the names there are (backends, models, streams)."""
    if name not in registry:
        raise UnknownNameError(kind, name, registry)
    return registry[name]


class BackendUnavailable(SpdHwError, ImportError):
    """An optional backend (vendor SDK, pyrealsense2, hidapi, Manus SDK) is not installed."""


class CanBusError(SpdHwError):
    """The CAN bus cannot carry the configured traffic, or could not be opened."""


class MotorFault(SpdHwError):
    """A DM motor reported an error state or stopped answering."""


class RecorderError(SpdHwError, OSError):
    """The episode cannot be recorded (unwritable path, too little free disk, existing episode)."""
