"""Crash-safe row appends to chunked HDF5 datasets (internal; both episode writers use it).

The file is opened with `libver="latest"` and switched to SWMR mode once its datasets exist, so that the
file on disk is consistent after every flush: a writer killed at any point leaves a file that opens with
`h5py.File(path, "r", swmr=True)` and holds every row up to the last flush. Rows are buffered in memory
and written + flushed when `flush_every_s` of wall time has passed (checked at each append) or a chunk is
full, whichever comes first, and (with `background_flush`) by a thread when appends stop; the `n_rows`
counter is written after the data, so rows below it are whole.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import h5py
import numpy as np

from spd_data._errors import InvalidConfigError


class RowTable:
    """Resizable datasets sharing the row axis, plus an `n_rows` counter and a `complete` marker dataset."""

    def __init__(
        self,
        f: h5py.File,
        columns: dict[str, tuple[tuple[int, ...], Any]],
        *,
        chunk_rows: int,
        flush_every_s: float,
        group: str = "/",
        compression: str | None = None,
        background_flush: bool = False,
    ):
        self._f = f
        self._lock = threading.RLock()
        """Held by every write to the file (appends, flushes, the owner's other writes)."""
        self._group = f.require_group(group)
        self._columns = columns
        self._chunk_rows = int(chunk_rows)
        self._flush_every_s = float(flush_every_s)
        self._buffers: dict[str, list[Any]] = {name: [] for name in columns}
        for name, (tail, dtype) in columns.items():
            vlen = h5py.check_vlen_dtype(np.dtype(dtype)) is not None
            self._group.create_dataset(
                name,
                shape=(0, *tail),
                maxshape=(None, *tail),
                chunks=(self._chunk_rows, *tail),
                dtype=dtype,
                compression=None if vlen else compression,
            )
        self._n_rows_ds = self._group.create_dataset("n_rows", data=np.zeros(1, np.int64))
        self._complete_ds = self._group.create_dataset("complete", data=np.zeros(1, np.uint8))
        self.n_written = 0
        self._last_flush = time.monotonic()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if background_flush:
            # rows buffered while the caller stops appending (a pause, a stall) still reach the disk in time
            self._thread = threading.Thread(target=self._flush_loop, name="spd-data-flush", daemon=True)
            self._thread.start()

    @property
    def lock(self) -> threading.RLock:
        return self._lock

    def _flush_loop(self) -> None:
        while not self._stop.wait(self._flush_every_s / 4):
            with self._lock:
                if self.n_buffered and time.monotonic() - self._last_flush >= self._flush_every_s:
                    self.flush()

    def stop(self) -> None:
        """Stop the background flusher (before the file is closed)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    @property
    def n_buffered(self) -> int:
        return len(next(iter(self._buffers.values()))) if self._buffers else 0

    def append(self, **row: Any) -> None:
        with self._lock:
            self._append(row)

    def _append(self, row: dict[str, Any]) -> None:
        if row.keys() != self._buffers.keys():
            missing = sorted(set(self._buffers) - set(row))
            extra = sorted(set(row) - set(self._buffers))
            raise InvalidConfigError(
                f"row fields differ: missing {missing}, unknown {extra}; the fields are {sorted(self._buffers)}"
            )
        for name, value in row.items():
            self._buffers[name].append(value)
        if self.n_buffered >= self._chunk_rows or time.monotonic() - self._last_flush >= self._flush_every_s:
            self.flush()

    def flush(self) -> None:
        with self._lock:
            self._flush()

    def _flush(self) -> None:
        n_new = self.n_buffered
        if n_new:
            n0 = self.n_written
            for name, values in self._buffers.items():
                ds = self._group[name]
                ds.resize(n0 + n_new, axis=0)
                if h5py.check_vlen_dtype(ds.dtype) is not None:
                    for i, v in enumerate(values):
                        ds[n0 + i] = np.asarray(v, dtype=np.uint8)
                else:
                    ds[n0:] = np.asarray(values, dtype=ds.dtype)
                values.clear()
            self.n_written = n0 + n_new
            self._n_rows_ds[0] = self.n_written
        self._f.flush()
        self._last_flush = time.monotonic()

    def mark_complete(self) -> None:
        """Flush, then write the completion marker and flush again: the marker is the last thing written."""
        self.stop()
        with self._lock:
            self._flush()
            self._complete_ds[0] = 1
            self._f.flush()


def open_episode_file(path) -> h5py.File:
    """Open an episode's HDF5 file for reading, or raise `EpisodeFormatError` naming the file and why."""
    from pathlib import Path

    from spd_data._errors import EpisodeFormatError

    path = Path(path)
    if not path.is_file():
        raise EpisodeFormatError(path, "no such file")
    try:
        return open_for_read(str(path))[0]
    except OSError as e:
        raise EpisodeFormatError(path, f"not a readable HDF5 file (truncated or corrupt?): {e}") from e


def open_for_read(path: str) -> tuple[h5py.File, bool]:
    """Open an HDF5 file for reading; returns (file, opened_via_swmr). A writer that is still running or was
    killed leaves the file flagged as open for writing: such a file is opened in SWMR read mode."""
    try:
        return h5py.File(path, "r"), False
    except OSError as e:
        if "already open for write" not in str(e):
            raise
        return h5py.File(path, "r", swmr=True, libver="latest"), True
