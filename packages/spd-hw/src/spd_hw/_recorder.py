"""The episode recorder: one HDF5 file per stream, crash-safe, with metadata and a completion marker.

Layout (`spd.real_episode` v1; spd-data's `read_real_episode` reads it):

    <root>/<episode_id>/
        episode.json      metadata: episode_id, operator, task, calibration (motor map, zero offsets),
                          software versions, start_ns / stop_ns (monotonic), host time, per-stream sample
                          counts and dropped samples, error (if recording stopped on one); rewritten at stop
        <stream>.h5       attrs schema="spd.real_episode", schema_version=1, stream=<name>, rate_hz=<nominal>
                          t_ns (N,) int64: each sample's own monotonic timestamp [ns], strictly increasing
                          data datasets (N, ...) per `EPISODE_STREAMS` (below)
        COMPLETE          empty file, written last, only after a clean stop

Streams (`EPISODE_STREAMS`):
    cam_top, cam_left_wrist, cam_right_wrist (30 Hz, native camera rate):
        jpeg (N,) vlen uint8 (h5py.vlen_dtype(np.uint8)), t_ns = capture time, publish_t_ns (N,) int64
    left_arm, right_arm (120 Hz): q_rad, dq_rad_s, tau_nm, q_target_rad (N, 6) float64,
        motor_state (N, 6) uint8, temp_mosfet_c, temp_rotor_c (N, 6) float32, safety, fault (N,) uint8,
        command_t_ns (N,) int64
    left_hand, right_hand (120 Hz): q_rad, q_target_rad (N, 22) float64
    command (60 Hz): command (N, 56) float64

Crash safety: datasets are chunked and resizable; rows are buffered in memory and appended to every file
in one batch at least every `flush_every_s` (0.25 s), followed by `File.flush()`. All datasets of a file
therefore grow together. A recorder killed with SIGKILL leaves files that open with plain h5py and hold
every sample up to the last flush (<= 0.25 s + one flush before the kill; the contract is <= 1 s); only
COMPLETE is missing. Files use HDF5's default (earliest) format: no SWMR flag that a crash could leave set.

Before recording starts (`preflight_episode_root`), the root must be a writable directory with at least
`min_free_bytes` free; otherwise `RecorderError` says which. A write error during recording (disk full)
stops the recording, keeps everything already flushed, records the error in episode.json and writes no
COMPLETE. Nothing is ever deleted.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.metadata
import json
import logging
import os
import shutil
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from spd_hw._errors import RecorderError, UnknownNameError
from spd_hw._node_settings import RecorderSettings

_log = logging.getLogger(__name__)

SCHEMA = "spd.real_episode"
SCHEMA_VERSION = 1
VLEN_U8 = h5py.vlen_dtype(np.uint8)


@dataclasses.dataclass(frozen=True)
class StreamSpec:
    """A stream's nominal rate and its data datasets: name -> (dtype, per-sample shape); "vlen" for JPEG."""

    rate_hz: float
    datasets: dict[str, tuple[Any, tuple[int, ...]]]


_CAM = StreamSpec(30.0, {"jpeg": (VLEN_U8, ()), "publish_t_ns": (np.int64, ())})
_ARM = StreamSpec(
    120.0,
    {
        "q_rad": (np.float64, (6,)),
        "dq_rad_s": (np.float64, (6,)),
        "tau_nm": (np.float64, (6,)),
        "q_target_rad": (np.float64, (6,)),
        "motor_state": (np.uint8, (6,)),
        "temp_mosfet_c": (np.float32, (6,)),
        "temp_rotor_c": (np.float32, (6,)),
        "safety": (np.uint8, ()),
        "fault": (np.uint8, ()),
        "command_t_ns": (np.int64, ()),
    },
)
_HAND = StreamSpec(120.0, {"q_rad": (np.float64, (22,)), "q_target_rad": (np.float64, (22,))})
EPISODE_STREAMS: dict[str, StreamSpec] = {
    "cam_top": _CAM,
    "cam_left_wrist": _CAM,
    "cam_right_wrist": _CAM,
    "left_arm": _ARM,
    "right_arm": _ARM,
    "left_hand": _HAND,
    "right_hand": _HAND,
    "command": StreamSpec(60.0, {"command": (np.float64, (56,))}),
}
"""Every stream of a real episode (literal registry)."""


def preflight_episode_root(root: str | os.PathLike, min_free_bytes: int = 1 << 30) -> Path:
    """Check that `root` can take an episode: a writable directory (created if missing) with enough space."""
    root = Path(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise RecorderError(f"episode root {root} cannot be created: {e.strerror or e}") from e
    if not root.is_dir():
        raise RecorderError(f"episode root {root} is not a directory")
    probe = root / f".spd-write-probe-{os.getpid()}"
    try:
        probe.write_bytes(b"x")
        probe.unlink()
    except OSError as e:
        raise RecorderError(f"episode root {root} is not writable: {e.strerror or e}") from e
    free = shutil.disk_usage(root).free
    if free < min_free_bytes:
        raise RecorderError(
            f"episode root {root} has {free / 2**20:.0f} MiB free, less than the required "
            f"{min_free_bytes / 2**20:.0f} MiB (disk full?)"
        )
    return root


def software_versions() -> dict[str, str]:
    out = {}
    for dist in (
        "spd-hw",
        "spd-sim",
        "spd-retarget",
        "spd-data",
        "mujoco",
        "numpy",
        "h5py",
        "pyzmq",
        "python-can",
        "opencv-python-headless",
    ):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            continue
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        out["git"] = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=2, cwd=Path(__file__).parent
        ).stdout.strip()
    return out


class _StreamFile:
    def __init__(self, path: Path, name: str, spec: StreamSpec, chunk_rows: int):
        self.f = h5py.File(path, "x")
        self.f.attrs["schema"] = SCHEMA
        self.f.attrs["schema_version"] = SCHEMA_VERSION
        self.f.attrs["stream"] = name
        self.f.attrs["rate_hz"] = spec.rate_hz
        self.spec = spec
        self.ds = {
            "t_ns": self.f.create_dataset("t_ns", (0,), np.int64, maxshape=(None,), chunks=(chunk_rows,))
        }
        for ds_name, (dtype, shape) in spec.datasets.items():
            self.ds[ds_name] = self.f.create_dataset(
                ds_name, (0, *shape), dtype, maxshape=(None, *shape), chunks=(chunk_rows, *shape)
            )
        self.n_rows_ds = self.f.create_dataset("n_rows", data=np.zeros(1, np.int64))
        self.complete_ds = self.f.create_dataset("complete", data=np.zeros(1, np.uint8))
        self.f.flush()
        self.rows: list[tuple[int, dict]] = []
        self.n = 0
        self.last_t_ns = -1
        self.dropped = 0

    def append(self, t_ns: int, data: dict) -> bool:
        if t_ns <= self.last_t_ns:
            self.dropped += 1  # time must strictly increase (a duplicate or a restarted publisher's old data)
            return False
        self.last_t_ns = t_ns
        self.rows.append((t_ns, data))
        return True

    def flush(self) -> None:
        if self.rows:
            k = len(self.rows)
            n1 = self.n + k
            for ds in self.ds.values():
                ds.resize(n1, axis=0)
            self.ds["t_ns"][self.n : n1] = np.array([t for t, _ in self.rows], np.int64)
            for name, (dtype, shape) in self.spec.datasets.items():
                if dtype is VLEN_U8:  # row by row: equal-length rows would broadcast as a 2-D block
                    for j, (_, d) in enumerate(self.rows):
                        self.ds[name][self.n + j] = np.asarray(d[name], np.uint8).reshape(-1)
                else:
                    col = np.stack([np.asarray(d[name], dtype).reshape(shape) for _, d in self.rows])
                    self.ds[name][self.n : n1] = col
            self.rows = []
            self.f.flush()  # the rows first ...
            self.n = n1
            self.n_rows_ds[0] = n1  # ... then the count of whole rows, flushed on its own
        self.f.flush()

    def close(self, complete: bool) -> None:
        try:
            self.flush()
            if complete:
                self.complete_ds[0] = 1
                self.f.flush()
        finally:
            self.f.close()

    def abandon(self) -> None:
        """After a failed write: close without writing anything more (errors ignored)."""
        with contextlib.suppress(Exception):
            self.f.close()


class StreamRecorder:
    """Record one real-robot episode as one crash-safe HDF5 file per stream (`spd.real_episode`, layout above).

    `append(stream, t_ns, **data)` per sample (`t_ns` monotonic [ns], data shapes per `EPISODE_STREAMS`); `close()`
    finishes it. The recorder node (`run_recorder_node`) runs one per episode."""

    def __init__(
        self,
        root: str | os.PathLike,
        episode_id: str | None = None,
        metadata: dict | None = None,
        streams: tuple[str, ...] = tuple(EPISODE_STREAMS),
        flush_every_s: float = 0.25,
        chunk_rows: int = 64,
        min_free_bytes: int = 1 << 30,
        stop_free_bytes: int = 64 << 20,
    ):
        unknown = [s for s in streams if s not in EPISODE_STREAMS]
        if unknown:
            raise UnknownNameError("stream", unknown[0], EPISODE_STREAMS)
        root = preflight_episode_root(root, min_free_bytes)
        self.episode_id = (
            episode_id or time.strftime("%Y%m%d-%H%M%S") + f"-{os.getpid()}-{time.monotonic_ns() % 10**6:06d}"
        )
        self.path = root / self.episode_id
        try:
            self.path.mkdir()
        except FileExistsError:
            raise RecorderError(f"episode {self.path} exists; refusing to overwrite it") from None
        self.flush_every_s = flush_every_s
        self.stop_free_bytes = stop_free_bytes
        self.start_ns = time.monotonic_ns()
        self.meta = {
            "episode_id": self.episode_id,
            "schema": SCHEMA,
            "schema_version": SCHEMA_VERSION,
            "start_ns": self.start_ns,
            "stop_ns": None,
            "start_unix_s": time.time(),
            "host": socket.gethostname(),
            "software_versions": software_versions(),
            "streams": list(streams),
            **(metadata or {}),
        }
        self._write_meta()
        self.files = {
            s: _StreamFile(self.path / f"{s}.h5", s, EPISODE_STREAMS[s], chunk_rows) for s in streams
        }
        self._last_flush = time.monotonic()
        self.error: str | None = None
        self.failed: set[str] = set()
        self.closed = False

    def _write_meta(self) -> None:
        tmp = self.path / "episode.json.tmp"
        tmp.write_text(json.dumps(self.meta, indent=2, sort_keys=True, default=str))
        os.replace(tmp, self.path / "episode.json")

    def append(self, stream: str, t_ns: int, **data) -> bool:
        """Queue one sample (flushed within `flush_every_s`). False if dropped (time not increasing)."""
        if self.closed:
            return False
        f = self.files.get(stream)
        if f is None:
            raise UnknownNameError("stream", stream, self.files)
        missing = [k for k in f.spec.datasets if k not in data]
        if missing:
            raise RecorderError(f"{stream}: sample lacks {missing}")
        ok = f.append(int(t_ns), data)
        self.maybe_flush()
        return ok

    def maybe_flush(self) -> None:
        if time.monotonic() - self._last_flush >= self.flush_every_s:
            self.flush()

    def flush(self) -> None:
        self._last_flush = time.monotonic()
        try:
            free = shutil.disk_usage(self.path).free
        except OSError:
            free = None
        if free is not None and free < self.stop_free_bytes:
            self._fail(
                f"disk nearly full ({free / 2**20:.0f} MiB free < {self.stop_free_bytes / 2**20:.0f} MiB)",
                clean=True,
            )
            return
        for name, f in self.files.items():
            try:
                f.flush()
            except (OSError, RuntimeError) as e:  # h5py raises RuntimeError for some failed writes
                self.failed.add(name)
                self._fail(f"writing {name}.h5 failed (disk full?): {e}", clean=False)
                return

    def _fail(self, error: str, clean: bool) -> None:
        _log.error("recorder: %s; stopping the recording, keeping what was written", error)
        self.error = error
        self.close(complete=False)

    def counts(self) -> dict[str, int]:
        return {s: f.n + len(f.rows) for s, f in self.files.items()}

    def close(self, complete: bool = True) -> None:
        """Flush and close every file, rewrite episode.json, then (if `complete`) write COMPLETE last."""
        if self.closed:
            return
        self.closed = True
        complete = complete and self.error is None
        for name, f in self.files.items():
            if name in self.failed:
                f.abandon()
                continue
            try:
                f.close(complete)
            except (OSError, RuntimeError) as e:
                self.error = self.error or f"closing {name}.h5 failed: {e}"
                complete = False
                f.abandon()
        self.meta.update(
            stop_ns=time.monotonic_ns(),
            samples={s: f.n for s, f in self.files.items()},
            dropped={s: f.dropped for s, f in self.files.items()},
            error=self.error,
        )
        try:
            self._write_meta()
            if complete and self.error is None:
                (self.path / "COMPLETE").write_bytes(b"")
        except OSError as e:
            _log.error("recorder: cannot finish %s: %s", self.path, e)


def _sample(stream: str, msg) -> tuple[int, dict]:
    """(t_ns, data) of a wire message for `stream` (the topic equals the stream name)."""
    f = msg.fields
    if stream == "command":
        return msg.t_ns, {"command": f["q_rad"]}
    if stream.startswith("cam_"):
        return int(f["capture_t_ns"]), {"jpeg": f["jpeg"], "publish_t_ns": msg.t_ns}
    return msg.t_ns, {k: f[k] for k in EPISODE_STREAMS[stream].datasets}


def run_recorder_node(name: str, settings: RecorderSettings, graph) -> int:
    """The recorder process (`RecorderSettings`): records `sources` from the start (`auto_start`) or from
    each press of the pedal's record button to the next."""
    from spd_hw._errors import MalformedMessage
    from spd_hw._messages import PedalState
    from spd_hw._node import Node

    node = Node.for_process(name, graph.run_dir)
    root = settings.root
    min_free = settings.min_free_bytes
    preflight_episode_root(root, min_free)  # a clear error before anything is recorded
    by_pub: dict[str, list[str]] = {}
    for stream, publisher in settings.sources.items():
        if stream not in EPISODE_STREAMS:
            raise UnknownNameError("stream", stream, EPISODE_STREAMS)
        by_pub.setdefault(publisher, []).append(stream)
    subs = [node.subscribe(pub, streams, mode="all") for pub, streams in by_pub.items()]
    pedal = node.subscribe(settings.pedal, [PedalState.TOPIC]) if settings.pedal else None
    metadata = dict(settings.metadata)
    state: dict[str, Any] = {
        "rec": None,
        "last_button": False,
        "episodes": [],
        "first_id": settings.episode_id,
    }

    def start() -> None:
        rec = StreamRecorder(
            root, state["first_id"], metadata, tuple(settings.sources), min_free_bytes=min_free
        )
        state["first_id"] = None
        state["rec"] = rec
        state["episodes"].append(str(rec.path))
        _log.info("%s: recording %s", name, rec.path)

    def stop() -> None:
        rec = state["rec"]
        if rec is not None:
            rec.close(complete=True)
            _log.info("%s: episode %s closed (%s)", name, rec.path, rec.meta.get("samples"))
        state["rec"] = None

    if settings.auto_start:
        start()

    def tick() -> None:
        if pedal is not None and pedal.poll():
            got = pedal.get(PedalState.TOPIC, PedalState)
            button = got[0].pressed("record") if got else False
            if button and not state["last_button"]:
                stop() if state["rec"] is not None else start()
            state["last_button"] = button
        rec = state["rec"]
        for sub in subs:
            for msg in sub.poll():
                if rec is None or rec.closed:
                    continue
                try:
                    t_ns, data = _sample(msg.topic, msg)
                    rec.append(msg.topic, t_ns, **data)
                except (MalformedMessage, KeyError, ValueError) as e:
                    node.rejects.reject(MalformedMessage("schema", f"{msg.topic}: {e}"))
        if rec is not None and not rec.closed:
            rec.maybe_flush()

    node.stats_hook = lambda: {
        "episodes": state["episodes"],
        "samples": state["rec"].counts() if state["rec"] is not None else {},
    }
    node.on_stop.append(stop)
    node.spin(settings.rate_hz, tick)
    node.close()
    return 0
