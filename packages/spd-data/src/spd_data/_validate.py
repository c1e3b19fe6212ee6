"""Validation of episodes on disk: one episode (sim file or real folder) or a whole tree, keeping the good.

`validate_episode(path)` reads an episode fully through its reader and returns a summary or raises the
reader's error (naming the file and the problem). `scan_episodes(root)` validates every episode under
`root` and returns the valid ones and a report of the others, so that a dataset build skips bad episodes,
reports them, and keeps everything else.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Literal

from spd_data._errors import EpisodeFormatError, SpdDataError
from spd_data._schema import COMPLETE_MARKER, EPISODE_JSON

EpisodeKind = Literal["sim", "real"]


@dataclasses.dataclass(frozen=True)
class EpisodeSummary:
    path: Path
    kind: EpisodeKind
    episode_id: str
    duration_s: float
    """Span of the episode's timestamps (sim: first to last tick; real: latest start to earliest end)."""


@dataclasses.dataclass(frozen=True)
class InvalidEpisode:
    path: Path
    error: str


def episode_kind(path: str | os.PathLike) -> EpisodeKind:
    """`sim` for a `.h5` file, `real` for a folder holding stream files or `episode.json`."""
    path = Path(path)
    if path.is_file() and path.suffix == ".h5":
        return "sim"
    if path.is_dir() and (
        (path / EPISODE_JSON).exists() or (path / COMPLETE_MARKER).exists() or any(path.glob("*.h5"))
    ):
        return "real"
    raise EpisodeFormatError(path, "neither a sim episode (.h5 file) nor a real episode folder")


def validate_episode(path: str | os.PathLike) -> EpisodeSummary:
    """Read the whole episode through its reader; raise its error (naming file and problem) if invalid."""
    path = Path(path)
    kind = episode_kind(path)
    if kind == "sim":
        from spd_data._sim_episode import read_sim_episode

        ep = read_sim_episode(path)
        span = (ep.t_ns[-1] - ep.t_ns[0]) * 1e-9 if ep.n_ticks else 0.0
        return EpisodeSummary(path, "sim", ep.episode_id, float(span))
    from spd_data._real_episode import read_real_episode

    real = read_real_episode(path)
    start = max(int(s.t_ns[0]) for s in real.streams.values())
    end = min(int(s.t_ns[-1]) for s in real.streams.values())
    if end <= start:
        raise EpisodeFormatError(path, "streams do not overlap in time")
    return EpisodeSummary(path, "real", real.episode_id, (end - start) * 1e-9)


def find_episodes(root: str | os.PathLike) -> list[Path]:
    """Sim episode files (`*.h5` not inside a real episode folder) and real episode folders under `root`."""
    root = Path(root)
    found: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(root):
        d = Path(dirpath)
        if EPISODE_JSON in filenames or COMPLETE_MARKER in filenames:
            found.append(d)
            dirnames.clear()
            continue
        found.extend(d / n for n in filenames if n.endswith(".h5"))
        dirnames.sort()
    return sorted(found)


def scan_episodes(
    paths: Iterable[str | os.PathLike] | str | os.PathLike,
) -> tuple[list[EpisodeSummary], list[InvalidEpisode]]:
    """Validate episodes (a root folder or a list of episode paths); returns (valid, invalid)."""
    if isinstance(paths, (str, os.PathLike)):
        paths = find_episodes(paths)
    good: list[EpisodeSummary] = []
    bad: list[InvalidEpisode] = []
    for p in paths:
        try:
            good.append(validate_episode(p))
        except SpdDataError as e:
            bad.append(InvalidEpisode(Path(p), str(e)))
    return good, bad
