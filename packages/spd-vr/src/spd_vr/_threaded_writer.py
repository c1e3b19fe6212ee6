"""Episode recording off the sim thread: spd-data's `SimEpisodeWriter` driven by a writer thread.

The sim thread only copies the state row (`mj_getState`, microseconds) and queues it; the writer thread
appends and flushes (HDF5 + lzf takes milliseconds per flush, which must not land inside a 60 Hz tick).
Rows and events stay in order (one queue). Crash safety is the writer's: rows reach the file at least every
`flush_every_s` (0.5 s), so a killed server loses well under a second. `close()` drains the queue first.
"""

from __future__ import annotations

import os
import queue
import threading

import mujoco
import numpy as np

from spd_data import STATE_SPEC, SimEpisodeWriter


class ThreadedSimEpisodeWriter:
    """Same calls as `SimEpisodeWriter` (`append`, `event`, `close`), executed on a writer thread."""

    def __init__(self, path: str | os.PathLike, model: mujoco.MjModel, task_sample: dict, **writer_kwargs):
        self.writer = SimEpisodeWriter(path, model, task_sample, **writer_kwargs)
        self.path = self.writer.path
        self.model = model
        self._state_size = mujoco.mj_stateSize(model, STATE_SPEC)
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._error: BaseException | None = None
        self.n_ticks = 0
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="spd-vr-episode-writer", daemon=True)
        self._thread.start()

    def append(self, t_ns: int, command: np.ndarray, data: mujoco.MjData, contact: tuple[bool, bool]) -> None:
        """Queue one row: `data`'s state now (before `command` is applied)."""
        self._check()
        state = np.empty(self._state_size)
        mujoco.mj_getState(self.model, data, state, STATE_SPEC)
        self._queue.put(("row", int(t_ns), np.array(command, dtype=np.float64), state, tuple(contact)))
        self.n_ticks += 1

    def event(self, kind: str, t_ns: int, detail: dict | None = None) -> None:
        self._check()
        self._queue.put(("event", kind, int(t_ns), detail))

    def close(self, *, complete: bool = True) -> None:
        """Write everything queued, then close (completion marker last when `complete`). Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(("close", complete))
        self._thread.join()
        if self._error is not None:
            raise self._error

    def _check(self) -> None:
        if self._error is not None:
            raise self._error

    def _run(self) -> None:
        w = self.writer
        while True:
            item = self._queue.get()
            try:
                if item[0] == "row":
                    _, t_ns, command, state, contact = item
                    w.append_state(t_ns, command, state, contact)
                elif item[0] == "event":
                    w.event(item[1], item[2], item[3])
                else:
                    w.close(complete=item[1])
                    return
            except BaseException as e:  # surfaced on the sim thread at the next call
                self._error = e
                if item[0] == "close":
                    return
