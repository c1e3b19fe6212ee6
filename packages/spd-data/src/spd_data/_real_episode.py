"""Real episodes: the per-stream HDF5 layout spd-hw's recorder writes, its reader and a reference writer.

Layout (`spd.real_episode` v1):

    <root>/<episode_id>/
        episode.json          metadata (free-form JSON object: operator, task, scene, robot serials, ...)
        <stream>.h5           one file per stream of `schema.REAL_STREAMS`:
            attrs  schema="spd.real_episode", schema_version=1, stream=<name>, rate_hz=<nominal rate>
            t_ns   (N,) int64, monotonic [ns], strictly increasing: each sample's own timestamp
            data   camera: jpeg (N,) vlen uint8 (one JPEG per frame, native rate)
                   arm/hand: q_rad (N, 6|22) float64, optional dq_rad_s, tau_nm (same shape)
                   command: command (N, 56) float64
            n_rows, complete (optional, written by `RealEpisodeWriter`; rows below n_rows are whole)
        COMPLETE              empty marker file written last

The reader checks every file (schema, version, stream name, shapes, dtypes, monotonic time) and raises an
error naming the file and the problem. Time is only ever taken from `t_ns`, never from a sample index.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from spd_data._errors import (
    EpisodeFormatError,
    IncompleteEpisodeError,
    InvalidConfigError,
    MissingStreamError,
)
from spd_data._rows_h5 import RowTable, open_episode_file
from spd_data._schema import (
    COMPLETE_MARKER,
    EPISODE_JSON,
    REAL_SCHEMA,
    REAL_SCHEMA_VERSION,
    REAL_STREAMS,
    check_version,
    migrate,
)


@dataclasses.dataclass
class RealStream:
    """One stream: N samples with their own timestamps."""

    name: str
    rate_hz: float
    t_ns: np.ndarray
    """(N,) int64 [ns]."""
    data: dict[str, Any]
    """dataset name -> (N, ...) array; camera `jpeg` is a list of N 1-D uint8 arrays."""

    @property
    def n(self) -> int:
        return int(self.t_ns.shape[0])


@dataclasses.dataclass
class RealEpisode:
    path: Path
    episode_id: str
    metadata: dict[str, Any]
    streams: dict[str, RealStream]
    complete: bool


def read_real_stream(path: str | os.PathLike, *, expect_stream: str | None = None) -> RealStream:
    """Read and validate one `<stream>.h5` file."""
    path = Path(path)
    f = open_episode_file(path)
    try:
        with f:
            raw = _read_stream_raw(f, path)
    except (OSError, KeyError, ValueError) as e:
        if isinstance(e, EpisodeFormatError):
            raise
        raise EpisodeFormatError(path, f"corrupt or truncated stream file: {e}") from e
    name = raw["stream"]
    if expect_stream is not None and name != expect_stream:
        raise EpisodeFormatError(path, f"file holds stream {name!r}, expected {expect_stream!r}")
    return RealStream(name=name, rate_hz=raw["rate_hz"], t_ns=raw["t_ns"], data=raw["data"])


def _read_stream_raw(f: h5py.File, path: Path) -> dict[str, Any]:
    a = f.attrs
    schema = a.get("schema")
    schema = schema.decode() if isinstance(schema, bytes) else schema
    if schema != REAL_SCHEMA:
        raise EpisodeFormatError(path, f"schema attribute is {schema!r}, expected {REAL_SCHEMA!r}")
    if "schema_version" not in a:
        raise EpisodeFormatError(path, "no schema_version attribute")
    version = int(a["schema_version"])
    check_version(str(path), REAL_SCHEMA, version, REAL_SCHEMA_VERSION)
    name = a.get("stream")
    name = name.decode() if isinstance(name, bytes) else name
    if name not in REAL_STREAMS:
        raise EpisodeFormatError(path, f"unknown stream {name!r}; valid streams: {', '.join(REAL_STREAMS)}")
    if "rate_hz" not in a:
        raise EpisodeFormatError(path, "no rate_hz attribute")
    spec = REAL_STREAMS[name]
    if "t_ns" not in f:
        raise EpisodeFormatError(path, "no t_ns dataset")
    n = f["t_ns"].shape[0]
    if "n_rows" in f:
        n = min(n, int(f["n_rows"][0]))
    raw: dict[str, Any] = {"stream": name, "rate_hz": float(a["rate_hz"]), "data": {}}
    t_ns = f["t_ns"][:n]
    if t_ns.dtype != np.int64:
        raise EpisodeFormatError(path, f"t_ns has dtype {t_ns.dtype}, expected int64")
    if n > 1 and np.any(np.diff(t_ns) <= 0):
        i = int(np.argmax(np.diff(t_ns) <= 0)) + 1
        raise EpisodeFormatError(path, f"t_ns is not strictly increasing at sample {i}")
    raw["t_ns"] = t_ns
    for ds_name, ds_spec in spec.datasets.items():
        if ds_name not in f:
            if ds_spec.required:
                raise EpisodeFormatError(path, f"stream {name!r} lacks dataset {ds_name!r}")
            continue
        ds = f[ds_name]
        if ds.shape[0] < n:
            raise EpisodeFormatError(path, f"dataset {ds_name!r} has {ds.shape[0]} rows, t_ns has {n}")
        if ds_spec.vlen:
            if h5py.check_vlen_dtype(ds.dtype) is None:
                raise EpisodeFormatError(path, f"dataset {ds_name!r} must be vlen uint8, got {ds.dtype}")
            raw["data"][ds_name] = [np.asarray(x, dtype=np.uint8) for x in ds[:n]]
        else:
            if ds.shape[1:] != ds_spec.tail:
                raise EpisodeFormatError(
                    path,
                    f"dataset {ds_name!r} has shape {ds.shape}, expected (N, {', '.join(map(str, ds_spec.tail))})",
                )
            if not np.issubdtype(ds.dtype, np.floating):
                raise EpisodeFormatError(path, f"dataset {ds_name!r} has dtype {ds.dtype}, expected float")
            raw["data"][ds_name] = ds[:n].astype(np.float64)
    return migrate(raw, REAL_SCHEMA, version, REAL_SCHEMA_VERSION, str(path))


def read_real_episode(
    path: str | os.PathLike, *, streams: tuple[str, ...] | None = None, allow_incomplete: bool = False
) -> RealEpisode:
    """Read and validate a real episode folder (every stream of `REAL_STREAMS`, or only `streams`).

    Raises `MissingStreamError` for an absent stream file, `IncompleteEpisodeError` without `COMPLETE`
    (unless `allow_incomplete`), `EpisodeFormatError`/`SchemaVersionError` for a bad file, each naming it.
    """
    path = Path(path)
    if not path.is_dir():
        raise EpisodeFormatError(path, "not a real episode folder (no such directory)")
    complete = (path / COMPLETE_MARKER).is_file()
    if not complete and not allow_incomplete:
        raise IncompleteEpisodeError(path, f"no {COMPLETE_MARKER} marker (recorder killed or still running)")
    wanted = tuple(REAL_STREAMS) if streams is None else streams
    unknown = [s for s in wanted if s not in REAL_STREAMS]
    if unknown:
        raise InvalidConfigError(f"unknown stream(s) {unknown}; valid streams: {', '.join(REAL_STREAMS)}")
    missing = [s for s in wanted if not (path / f"{s}.h5").is_file()]
    if missing:
        present = sorted(p.stem for p in path.glob("*.h5"))
        raise MissingStreamError(path, f"missing stream file(s) {missing}; present: {present}")
    meta_path = path / EPISODE_JSON
    metadata: dict[str, Any] = {}
    if meta_path.is_file():
        try:
            metadata = json.loads(meta_path.read_text())
        except json.JSONDecodeError as e:
            raise EpisodeFormatError(meta_path, f"not valid JSON: {e}") from e
    elif complete:
        raise EpisodeFormatError(path, f"no {EPISODE_JSON}")
    loaded = {s: read_real_stream(path / f"{s}.h5", expect_stream=s) for s in wanted}
    empty = [s for s, st in loaded.items() if st.n == 0]
    if empty:
        raise EpisodeFormatError(path, f"stream(s) {empty} hold no samples")
    return RealEpisode(
        path=path,
        episode_id=str(metadata.get("episode_id", path.name)),
        metadata=metadata,
        streams=loaded,
        complete=complete,
    )


class RealEpisodeWriter:
    """Reference writer of the real layout (crash-safe like the sim writer); spd-hw's recorder may adopt it.

    `append(stream, t_ns, **data)` per sample; `close()` writes `COMPLETE` last. Each stream file flushes at
    least every `flush_every_s`. Streams not yet appended to are created at the first append.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        episode_id: str,
        metadata: dict[str, Any] | None = None,
        *,
        flush_every_s: float = 0.5,
        chunk_rows: int = 120,
    ):
        self.path = Path(root) / episode_id
        if self.path.exists():
            raise EpisodeFormatError(self.path, "refusing to overwrite an existing episode folder")
        self.path.mkdir(parents=True)
        meta = {"episode_id": episode_id, **(metadata or {})}
        (self.path / EPISODE_JSON).write_text(json.dumps(meta, indent=2, sort_keys=True))
        self._flush_every_s = flush_every_s
        self._chunk_rows = chunk_rows
        self._files: dict[str, tuple[h5py.File, RowTable]] = {}
        self._last_t: dict[str, int] = {}

    def _open(self, stream: str) -> RowTable:
        if stream not in REAL_STREAMS:
            raise InvalidConfigError(f"unknown stream {stream!r}; valid streams: {', '.join(REAL_STREAMS)}")
        spec = REAL_STREAMS[stream]
        f = h5py.File(self.path / f"{stream}.h5", "x", libver="latest")
        f.attrs["schema"] = REAL_SCHEMA
        f.attrs["schema_version"] = REAL_SCHEMA_VERSION
        f.attrs["stream"] = stream
        f.attrs["rate_hz"] = spec.nominal_rate_hz
        cols: dict[str, tuple[tuple[int, ...], Any]] = {"t_ns": ((), np.int64)}
        for name, ds in spec.datasets.items():
            if ds.required:
                cols[name] = ((), h5py.vlen_dtype(np.uint8)) if ds.vlen else (ds.tail, np.float64)
        table = RowTable(
            f, cols, chunk_rows=self._chunk_rows, flush_every_s=self._flush_every_s, background_flush=True
        )
        f.swmr_mode = True
        self._files[stream] = (f, table)
        return table

    def append(self, stream: str, t_ns: int, **data: Any) -> None:
        table = self._files[stream][1] if stream in self._files else self._open(stream)
        t_ns = int(t_ns)
        if stream in self._last_t and t_ns <= self._last_t[stream]:
            raise InvalidConfigError(f"{stream}: t_ns must increase: {t_ns} after {self._last_t[stream]}")
        self._last_t[stream] = t_ns
        table.append(t_ns=t_ns, **data)

    def close(self, *, complete: bool = True) -> None:
        for f, table in self._files.values():
            if complete:
                table.mark_complete()
            else:
                table.stop()
                table.flush()
            f.close()
        self._files.clear()
        if complete:
            (self.path / COMPLETE_MARKER).write_bytes(b"")

    def __enter__(self) -> RealEpisodeWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(complete=exc_type is None)
