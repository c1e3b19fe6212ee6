"""Errors of spd-data. Each names the file and the problem; format errors name the versions involved."""

from __future__ import annotations

import os


class SpdDataError(Exception):
    """Root of every error raised by spd_data."""


class EpisodeFormatError(SpdDataError, ValueError):
    """A file or folder that does not hold a valid episode: names the path and what is wrong with it."""

    def __init__(self, path: str | os.PathLike, problem: str):
        self.path = os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class SchemaVersionError(EpisodeFormatError):
    """A file of another schema version that no migration handles; names the file's and the supported version."""

    def __init__(self, path: str | os.PathLike, schema: str, found: int, supported: int):
        self.schema = schema
        self.found = found
        self.supported = supported
        super().__init__(
            path,
            f"{schema} schema version {found} found, but this spd-data reads version {supported} "
            f"and has no migration from version {found} to version {supported}",
        )


class MissingStreamError(EpisodeFormatError):
    """A real episode folder lacks a required stream; lists the streams it has and the ones required."""


class IncompleteEpisodeError(EpisodeFormatError):
    """An episode whose completion marker is missing (the writer was killed or is still running)."""


class ReplayMismatchError(SpdDataError):
    """A replayed sim episode diverged from its recorded state."""


class InvalidConfigError(SpdDataError, ValueError):
    """A configuration value out of range or an unknown name; lists the valid choices."""


class DatasetError(SpdDataError):
    """A training dataset folder that is missing, corrupt or inconsistent with its index."""


class MissingDependencyError(SpdDataError, ImportError):
    """An optional dependency (an extra of spd-data) is not installed; names the extra to install."""

    def __init__(self, module: str, extra: str, purpose: str):
        self.module = module
        self.extra = extra
        super().__init__(f"{purpose} needs `{module}`: pip install 'spd-data[{extra}]'")


class RenderError(SpdDataError):
    """A renderer could not start (no OpenGL context, no Warp device)."""
