"""Errors of spd-sim. Each names what was asked for and the valid choices."""

from __future__ import annotations

from collections.abc import Iterable


class SpdSimError(Exception):
    """Root of every error raised by spd_sim."""


class UnknownNameError(SpdSimError, KeyError):
    """A scene, task, camera or asset name that does not exist; lists the names that do."""

    def __init__(self, kind: str, name: str, valid: Iterable[str]):
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        super().__init__(f"unknown {kind} {name!r}; valid {kind}s: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would repr() the message
        return self.args[0]


class InvalidInputError(SpdSimError, ValueError):
    """A value of the wrong shape, range or kind (a joint array, a command, a side, a scene that a rubric
    does not fit); the message names it and what is valid."""


class InvalidTaskSample(SpdSimError, ValueError):
    """A task sample that does not match the registry (wrong task, scene, version or fields)."""


class MenagerieModelError(SpdSimError):
    """A robot model could not be resolved through mujoco-menagerie."""


class MissingDependencyError(SpdSimError, ImportError):
    """An optional dependency (an extra of spd-sim) is not installed; names the extra to install."""

    def __init__(self, module: str, extra: str, purpose: str):
        self.module = module
        self.extra = extra
        super().__init__(f"{purpose} needs `{module}`: pip install 'spd-sim[{extra}]'")
