"""Real episodes: the per-stream HDF5 layout, its reader and its one writer (`RealEpisodeWriter`, which
spd-hw's recorder node writes through).

Layout (`spd.real_episode` v1):

    <root>/<episode_id>/
        episode.json          metadata (JSON object: operator, task, calibration, software versions, ...;
                              rewritten at close with stop_ns, samples, dropped, rejected, error)
        <stream>.h5           one file per stream of `schema.REAL_STREAMS`:
            attrs  schema="spd.real_episode", schema_version=1, stream=<name>, rate_hz=<nominal rate>
            t_ns   (N,) int64, monotonic [ns], strictly increasing: each sample's own timestamp
            data   camera: jpeg (N,) vlen uint8 (one JPEG per frame, native rate), optional publish_t_ns
                   arm/hand: q_rad (N, 6|22) float64, optional dq_rad_s, tau_nm, q_target_rad, and for arms
                   motor_state, temp_mosfet_c, temp_rotor_c, safety, fault, command_t_ns
                   command: command (N, 56) float64
            n_rows (1,) int64: rows below it are whole (written and flushed after the rows)
            complete (1,) uint8: 1 once the file was closed cleanly
        COMPLETE              empty marker file written last, only after a clean close

The reader checks every file (schema, version, stream name, shapes, dtypes, monotonic time) and raises an
error naming the file and the problem. Time is only ever taken from `t_ns`, never from a sample index.
A stream whose last rows cannot be read (a writer killed mid-flush, a file cut short) is salvaged: the
reader keeps the longest prefix of rows that every dataset reads back and reports the rows it lost in
`RealStream.lost_rows`; only a file that does not open, or whose attributes are wrong, is rejected.

Crash safety of the writer (`RealEpisodeWriter`), one design for every stream type:
* HDF5's default (earliest) file format, no SWMR: a killed writer leaves files that open with plain
  `h5py.File(path, "r")` (no "open for write" flag a crash could leave set, no `h5clear`).
* Rows are buffered in memory and written to every dataset of a file together at least every
  `flush_every_s` (0.25 s: any append checks the clock, and `maybe_flush()` lets a caller flush while no
  samples arrive), then `File.flush()`; then `n_rows` is written and flushed on its own. A SIGKILL
  therefore loses at most the rows appended since the last flush (<= 0.25 s + one flush; the promise is
  <= 1 s), and every row below `n_rows` is whole.
* Variable-length rows (JPEG) live in HDF5's global heap, whose collections HDF5 fills and extends in place
  while a file stays open: a kill during a later flush could leave a collection that already holds rows
  below `n_rows` rewritten with a size past the file's recorded end ("actual len exceeds EOA"). A file with
  vlen datasets is therefore closed and reopened after every flush: HDF5 only puts new objects into
  collections it created or read during the current open, so rows below `n_rows` are never rewritten.
* Each sample is checked against the stream's schema (names, shapes, dtypes, finite where float) before it
  is buffered; a bad one raises `EpisodeFormatError` and leaves the writer and its buffers untouched.
  Samples whose `t_ns` does not increase are dropped and counted (a restarted publisher's old data).
* A write that fails (disk full, file-size limit), or free space below `stop_free_bytes`, stops the
  recording: every other file is closed whole, the error goes to episode.json, no COMPLETE is written.
  Nothing is deleted or overwritten.
Tested by `tests/test_real_episode_kill.py`: SIGKILL at random times over many trials, each file read with
plain h5py and with `read_real_episode`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import shutil
import time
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
from spd_data._rows_h5 import open_episode_file
from spd_data._schema import (
    COMPLETE_MARKER,
    EPISODE_JSON,
    REAL_SCHEMA,
    REAL_SCHEMA_VERSION,
    REAL_STREAMS,
    DatasetSpec,
    check_version,
    migrate,
)

_log = logging.getLogger(__name__)
VLEN_U8 = h5py.vlen_dtype(np.uint8)


@dataclasses.dataclass
class RealStream:
    """One stream: N samples with their own timestamps."""

    name: str
    rate_hz: float
    t_ns: np.ndarray
    """(N,) int64 [ns]."""
    data: dict[str, Any]
    """dataset name -> (N, ...) array; camera `jpeg` is a list of N 1-D uint8 arrays."""
    lost_rows: int = 0
    """Rows below the file's `n_rows` that could not be read back and were dropped (salvaged file)."""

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
    return RealStream(
        name=name,
        rate_hz=raw["rate_hz"],
        t_ns=raw["t_ns"],
        data=raw["data"],
        lost_rows=raw.get("lost_rows", 0),
    )


_READ_ERRORS = (OSError, RuntimeError, ValueError, KeyError, TypeError)
"""What h5py raises for a damaged dataset (truncated chunk, heap object past the end of the file)."""


def _read_rows(ds: h5py.Dataset, n: int, vlen: bool) -> Any:
    if vlen:
        return [np.asarray(x, dtype=np.uint8) for x in ds[:n]]
    return ds[:n]


def _readable_rows(ds: h5py.Dataset, n: int, vlen: bool) -> tuple[Any, int]:
    """(rows, k): the first k <= n rows of `ds`, k the longest prefix that reads back (binary search: a
    readable prefix stays readable when shortened)."""
    try:
        return _read_rows(ds, n, vlen), n
    except _READ_ERRORS:
        pass
    lo, hi = 0, n  # rows [0, lo) read; [0, hi) does not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        try:
            _read_rows(ds, mid, vlen)
            lo = mid
        except _READ_ERRORS:
            hi = mid
    return _read_rows(ds, lo, vlen), lo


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
    n_declared = n
    raw: dict[str, Any] = {"stream": name, "rate_hz": float(a["rate_hz"]), "data": {}}
    if f["t_ns"].dtype != np.int64:
        raise EpisodeFormatError(path, f"t_ns has dtype {f['t_ns'].dtype}, expected int64")
    columns: dict[str, tuple[h5py.Dataset, DatasetSpec]] = {}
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
        else:
            if ds.shape[1:] != ds_spec.tail:
                raise EpisodeFormatError(
                    path,
                    f"dataset {ds_name!r} has shape {ds.shape}, expected (N, {', '.join(map(str, ds_spec.tail))})",
                )
            want = np.dtype(ds_spec.dtype)
            if (want.kind == "f") != (ds.dtype.kind == "f") or ds.dtype.kind not in "fiub":
                raise EpisodeFormatError(path, f"dataset {ds_name!r} has dtype {ds.dtype}, expected {want}")
        columns[ds_name] = (ds, ds_spec)
    t_ns, n = _readable_rows(f["t_ns"], n, vlen=False)
    data: dict[str, Any] = {}
    for ds_name, (ds, ds_spec) in columns.items():
        data[ds_name], k = _readable_rows(ds, n, ds_spec.vlen)
        n = min(n, k)
    t_ns = t_ns[:n]
    for ds_name, (_ds, ds_spec) in columns.items():
        rows = data[ds_name][:n]
        raw["data"][ds_name] = rows if ds_spec.vlen else np.asarray(rows).astype(ds_spec.dtype)
    if n < n_declared:
        _log.warning("%s: salvaged %d of %d rows (the last rows do not read back)", path, n, n_declared)
    raw["lost_rows"] = n_declared - n
    if n > 1 and np.any(np.diff(t_ns) <= 0):
        i = int(np.argmax(np.diff(t_ns) <= 0)) + 1
        raise EpisodeFormatError(path, f"t_ns is not strictly increasing at sample {i}")
    raw["t_ns"] = t_ns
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


JOINT_DATASET_UNITS = {
    "q_rad": "rad",
    "q_target_rad": "rad",
    "dq_rad_s": "rad/s",
    "tau_nm": "N*m",
    "temp_mosfet_c": "degC",
    "temp_rotor_c": "degC",
    "motor_state": "code",
    "command": "rad",
}
"""Units of the per-joint datasets of the arm, hand and command streams (their `units` attribute)."""


def _joint_attrs(ds: h5py.Dataset, stream: str, name: str) -> None:
    """A per-joint dataset says its units and joint names (the stream's slice of the 56)."""
    from spd_data._schema import write_joint_attrs
    from spd_sim.joints import JOINT_NAMES, SLICES

    if name not in JOINT_DATASET_UNITS or len(ds.shape) != 2:
        return
    names = JOINT_NAMES if stream == "command" else JOINT_NAMES[SLICES[stream]] if stream in SLICES else None
    if names is not None and ds.shape[1] == len(names):
        write_joint_attrs(ds, tuple(names), JOINT_DATASET_UNITS[name])


class _StreamFile:
    """One `<stream>.h5` being written: buffered rows, flushed together (see the module docstring)."""

    def __init__(self, path: Path, stream: str, datasets: tuple[str, ...], chunk_rows: int):
        spec = REAL_STREAMS[stream]
        self.path = path
        self.stream = stream
        self.specs = {name: spec.datasets[name] for name in datasets}
        self.vlen = any(d.vlen for d in self.specs.values())
        f = h5py.File(path, "x")
        f.attrs["schema"] = REAL_SCHEMA
        f.attrs["schema_version"] = REAL_SCHEMA_VERSION
        f.attrs["stream"] = stream
        f.attrs["rate_hz"] = spec.nominal_rate_hz
        f.create_dataset("t_ns", (0,), np.int64, maxshape=(None,), chunks=(chunk_rows,))
        for name, d in self.specs.items():
            dtype = VLEN_U8 if d.vlen else np.dtype(d.dtype)
            ds = f.create_dataset(
                name, (0, *d.tail), dtype, maxshape=(None, *d.tail), chunks=(chunk_rows, *d.tail)
            )
            _joint_attrs(ds, stream, name)
        f["t_ns"].attrs["units"] = "ns"
        f.create_dataset("n_rows", data=np.zeros(1, np.int64))
        f.create_dataset("complete", data=np.zeros(1, np.uint8))
        f.flush()
        self.f = f
        self.rows_t: list[int] = []
        self.rows: dict[str, list[np.ndarray]] = {name: [] for name in self.specs}
        self.n = 0
        self.last_t_ns: int | None = None
        self.dropped = 0
        self.rejected = 0

    def check(self, data: dict[str, Any]) -> dict[str, np.ndarray]:
        """The sample's arrays in the file's dtypes, or `EpisodeFormatError` naming what does not fit."""
        if data.keys() != self.specs.keys():
            missing = sorted(set(self.specs) - set(data))
            extra = sorted(set(data) - set(self.specs))
            raise EpisodeFormatError(
                self.path, f"sample fields differ from the stream's: missing {missing}, unknown {extra}"
            )
        out = {}
        for name, d in self.specs.items():
            try:
                a = np.asarray(data[name])
            except (TypeError, ValueError) as e:
                raise EpisodeFormatError(self.path, f"{name}: not an array ({e})") from None
            if d.vlen:
                if a.ndim != 1 or a.dtype != np.uint8:
                    raise EpisodeFormatError(self.path, f"{name}: {a.dtype}{a.shape}, expected uint8 (n,)")
            else:
                want = np.dtype(d.dtype)
                if a.shape != d.tail or a.dtype.kind not in ("fiub" if want.kind == "f" else "iub"):
                    raise EpisodeFormatError(
                        self.path, f"{name}: {a.dtype}{a.shape}, expected {want}{d.tail}"
                    )
                if want.kind == "f" and not np.all(np.isfinite(a)):
                    raise EpisodeFormatError(self.path, f"{name}: non-finite values")
                a = a.astype(want)
            out[name] = a
        return out

    def append(self, t_ns: int, data: dict[str, np.ndarray]) -> bool:
        if self.last_t_ns is not None and t_ns <= self.last_t_ns:
            self.dropped += 1
            return False
        self.last_t_ns = t_ns
        self.rows_t.append(t_ns)
        for name, a in data.items():
            self.rows[name].append(a)
        return True

    @property
    def n_buffered(self) -> int:
        return len(self.rows_t)

    def flush(self) -> None:
        k = len(self.rows_t)
        if k:
            f, n0, n1 = self.f, self.n, self.n + k
            f["t_ns"].resize(n1, axis=0)
            f["t_ns"][n0:n1] = np.asarray(self.rows_t, np.int64)
            for name, d in self.specs.items():
                ds = f[name]
                ds.resize(n1, axis=0)
                if d.vlen:  # row by row: equal-length rows would broadcast as a 2-D block
                    for j, a in enumerate(self.rows[name]):
                        ds[n0 + j] = a
                else:
                    ds[n0:n1] = np.stack(self.rows[name])
                self.rows[name] = []
            self.rows_t = []
            f.flush()  # the rows first ...
            self.n = n1
            f["n_rows"][0] = n1  # ... then the count of whole rows, flushed on its own
            f.flush()
            if self.vlen:  # no heap collection holding rows below n_rows is ever written again
                f.close()
                self.f = h5py.File(self.path, "r+")

    def close(self, complete: bool) -> None:
        try:
            self.flush()
            if complete:
                self.f["complete"][0] = 1
                self.f.flush()
        finally:
            self.f.close()

    def abandon(self) -> None:
        """After a failed write: close without writing anything more (errors ignored)."""
        with contextlib.suppress(Exception):
            self.f.close()


class RealEpisodeWriter:
    """The writer of the real layout (crash-safe, see the module docstring). spd-hw's recorder writes with it.

    `append(stream, t_ns, **data) -> bool` per sample (False: dropped, `t_ns` not increasing, or the writer
    stopped); `maybe_flush()` when no samples arrive; `close(complete=True)` writes `COMPLETE` last.
    `streams` creates those stream files now, each with the given optional datasets
    (`{stream: (dataset, ...)}` or a tuple of stream names: required datasets only); a stream not listed
    is created at its first append with the datasets that sample carries. `metadata` goes to episode.json
    with `episode_id`, `schema`, `schema_version`, `start_ns` (monotonic), `start_unix_s`; `close()` adds
    `stop_ns`, `samples`, `dropped`, `rejected` and `error`.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        episode_id: str,
        metadata: dict[str, Any] | None = None,
        *,
        streams: dict[str, tuple[str, ...]] | tuple[str, ...] | None = None,
        flush_every_s: float = 0.25,
        chunk_rows: int = 64,
        stop_free_bytes: int = 64 << 20,
    ):
        if not (0 < flush_every_s <= 1.0):
            raise InvalidConfigError(
                f"flush_every_s {flush_every_s} must be in (0, 1] s (the SIGKILL loss bound)"
            )
        self.path = Path(root) / episode_id
        if self.path.exists():
            raise EpisodeFormatError(self.path, "refusing to overwrite an existing episode folder")
        self.path.mkdir(parents=True)
        self.episode_id = episode_id
        self.flush_every_s = float(flush_every_s)
        self.stop_free_bytes = int(stop_free_bytes)
        self._chunk_rows = int(chunk_rows)
        self.start_ns = time.monotonic_ns()
        self.meta: dict[str, Any] = {
            "episode_id": episode_id,
            "schema": REAL_SCHEMA,
            "schema_version": REAL_SCHEMA_VERSION,
            "start_ns": self.start_ns,
            "stop_ns": None,
            "start_unix_s": time.time(),
            **(metadata or {}),
        }
        self._write_meta()
        self.files: dict[str, _StreamFile] = {}
        self.error: str | None = None
        self.failed: set[str] = set()
        self.closed = False
        self._last_flush = time.monotonic()
        if isinstance(streams, tuple):
            streams = {s: () for s in streams}
        for stream, optional in (streams or {}).items():
            self._open(stream, optional)

    def _open(self, stream: str, optional: tuple[str, ...] | Any) -> _StreamFile:
        if stream not in REAL_STREAMS:
            raise InvalidConfigError(f"unknown stream {stream!r}; valid streams: {', '.join(REAL_STREAMS)}")
        spec = REAL_STREAMS[stream]
        unknown = [d for d in optional if d not in spec.datasets]
        if unknown:
            raise InvalidConfigError(
                f"{stream}: unknown dataset(s) {unknown}; valid datasets: {', '.join(spec.datasets)}"
            )
        names = tuple(d for d, ds in spec.datasets.items() if ds.required or d in optional)
        sf = _StreamFile(self.path / f"{stream}.h5", stream, names, self._chunk_rows)
        self.files[stream] = sf
        return sf

    def _write_meta(self) -> None:
        tmp = self.path / (EPISODE_JSON + ".tmp")
        tmp.write_text(json.dumps(self.meta, indent=2, sort_keys=True, default=str))
        os.replace(tmp, self.path / EPISODE_JSON)

    def append(self, stream: str, t_ns: int, **data: Any) -> bool:
        """Check and queue one sample (flushed within `flush_every_s`). False if dropped or stopped;
        `EpisodeFormatError` (nothing queued) if it does not fit the stream's schema."""
        if self.closed:
            return False
        sf = self.files.get(stream)
        if sf is None:
            spec = REAL_STREAMS.get(stream)
            sf = self._open(stream, tuple(d for d in data if spec is not None and d in spec.datasets))
        try:
            t = int(t_ns)
            row = sf.check(data)
        except (TypeError, ValueError, OverflowError) as e:
            sf.rejected += 1
            if isinstance(e, EpisodeFormatError):
                raise
            raise EpisodeFormatError(sf.path, f"t_ns {t_ns!r} is not an integer") from None
        ok = sf.append(t, row)
        self.maybe_flush()
        return ok

    def maybe_flush(self) -> None:
        """Flush every file if `flush_every_s` has passed since the last flush."""
        if not self.closed and time.monotonic() - self._last_flush >= self.flush_every_s:
            self.flush()

    def flush(self) -> None:
        """Write every buffered row, then each file's `n_rows`; stops the recording on a failed write or
        when free space falls below `stop_free_bytes`."""
        if self.closed:
            return
        self._last_flush = time.monotonic()
        try:
            free = shutil.disk_usage(self.path).free
        except OSError:
            free = None
        if free is not None and free < self.stop_free_bytes:
            self._fail(
                f"disk nearly full ({free / 2**20:.0f} MiB free < {self.stop_free_bytes / 2**20:.0f} MiB)"
            )
            return
        for name, sf in self.files.items():
            try:
                sf.flush()
            except (
                OSError,
                RuntimeError,
                ValueError,
            ) as e:  # h5py raises RuntimeError for some failed writes
                self.failed.add(name)
                self._fail(f"writing {name}.h5 failed (disk full?): {e}")
                return

    def _fail(self, error: str) -> None:
        _log.error("%s: %s; stopping the recording, keeping what was written", self.path, error)
        self.error = error
        self.close(complete=False)

    def counts(self) -> dict[str, int]:
        """Samples per stream, written or buffered."""
        return {s: sf.n + sf.n_buffered for s, sf in self.files.items()}

    def close(self, *, complete: bool = True) -> None:
        """Flush and close every file, rewrite episode.json, then (if `complete` and no error) write COMPLETE
        last. A second call does nothing."""
        if self.closed:
            return
        self.closed = True
        complete = complete and self.error is None
        for name, sf in self.files.items():
            if name in self.failed:
                sf.abandon()
                continue
            try:
                sf.close(complete)
            except (OSError, RuntimeError, ValueError) as e:
                self.error = self.error or f"closing {name}.h5 failed: {e}"
                complete = False
                sf.abandon()
        self.meta.update(
            stop_ns=time.monotonic_ns(),
            samples={s: sf.n for s, sf in self.files.items()},
            dropped={s: sf.dropped for s, sf in self.files.items()},
            rejected={s: sf.rejected for s, sf in self.files.items()},
            error=self.error,
        )
        try:
            self._write_meta()
            if complete:
                (self.path / COMPLETE_MARKER).write_bytes(b"")
        except OSError as e:
            _log.error("%s: cannot finish the episode: %s", self.path, e)

    def __enter__(self) -> RealEpisodeWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(complete=exc_type is None)
