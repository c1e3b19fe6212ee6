"""Errors of spd-retarget. Each names what was wrong and, where there is a choice, the valid choices."""

from __future__ import annotations

from collections.abc import Iterable


class SpdRetargetError(Exception):
    """Root of every error raised by spd_retarget."""


class InvalidInputError(SpdRetargetError, ValueError):
    """An input array of the wrong shape, dtype or value range (the message names the argument and the shape)."""


class UnknownChoiceError(SpdRetargetError, KeyError):
    """A side, keypoint convention, solver, pose or method name that does not exist; lists the valid ones."""

    def __init__(self, kind: str, name: object, valid: Iterable[str]):
        self.kind = kind
        self.name = name
        self.valid = tuple(valid)
        super().__init__(f"unknown {kind} {name!r}; choose one of: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would repr() the message
        return self.args[0]


class CalibrationError(SpdRetargetError):
    """A calibration that cannot be fitted (missing poses, too few samples, degenerate data)."""


class CalibrationFileError(SpdRetargetError):
    """A calibration file that cannot be read: wrong format, unsupported version or missing fields."""


class MissingDependencyError(SpdRetargetError, ImportError):
    """An optional dependency (an extra of spd-retarget) is not installed; names the extra to install."""

    def __init__(self, module: str, extra: str, purpose: str):
        self.module = module
        self.extra = extra
        super().__init__(f"{purpose} needs `{module}`: pip install 'spd-retarget[{extra}]'")


class SolverError(SpdRetargetError):
    """The QP solver failed, or a requested solver is not installed."""


def check_choice(kind: str, name: object, valid: Iterable[str]) -> str:
    """Return `name` if it is one of `valid`, else raise `UnknownChoiceError` listing them."""
    valid = tuple(valid)
    if name not in valid:
        raise UnknownChoiceError(kind, name, valid)
    return str(name)
