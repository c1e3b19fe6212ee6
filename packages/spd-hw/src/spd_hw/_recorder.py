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

Writing: `StreamRecorder` writes through spd-data's `RealEpisodeWriter`, the one writer of the layout, so
there is one crash-safety design (see `spd_data._real_episode`): default HDF5 format (plain `h5py.File`
opens a SIGKILLed recorder's files), rows flushed together at least every `flush_every_s` (0.25 s) before
`n_rows`, JPEG files reopened after each flush; a SIGKILL loses at most the last second and every row below
`n_rows` reads back. Each sample is checked against the stream's schema before it is buffered: a bad one is
counted (`rejected` in episode.json) and dropped; the recording goes on.

The recorder node (`run_recorder_node`) checks every message against its `spd_hw._messages` class first
(shape, dtype; non-finite commands), counts and drops bad ones (`rejects` in its stats), and never marks an
episode COMPLETE after an exception: only a clean stop (pedal, SIGTERM) writes COMPLETE.

Before recording starts (`preflight_episode_root`), the root must be a writable directory with at least
`min_free_bytes` free; otherwise `RecorderError` says which. A write error during recording (disk full)
stops the recording, keeps everything already flushed, records the error in episode.json and writes no
COMPLETE. Nothing is ever deleted.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.metadata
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

import spd_data
from spd_hw._errors import MalformedMessage, RecorderError, UnknownNameError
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


class StreamRecorder:
    """Record one episode. `append(stream, t_ns, **data)` per sample; `close()` finishes it.

    A thin layer over `spd_data.RealEpisodeWriter` (the one writer): the root's preflight, the episode id,
    the recorder's metadata (host, software versions) and every dataset of `EPISODE_STREAMS` per file."""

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
        meta = {
            "host": socket.gethostname(),
            "software_versions": software_versions(),
            "streams": list(streams),
            **(metadata or {}),
        }
        try:
            self.writer = spd_data.RealEpisodeWriter(
                root,
                self.episode_id,
                meta,
                streams={s: tuple(EPISODE_STREAMS[s].datasets) for s in streams},
                flush_every_s=flush_every_s,
                chunk_rows=chunk_rows,
                stop_free_bytes=stop_free_bytes,
            )
        except spd_data.EpisodeFormatError as e:
            raise RecorderError(
                f"episode {root / self.episode_id} exists; refusing to overwrite it ({e})"
            ) from None
        self.path = self.writer.path
        self.meta = self.writer.meta
        self.rejected = 0

    @property
    def closed(self) -> bool:
        return self.writer.closed

    @property
    def error(self) -> str | None:
        return self.writer.error

    def append(self, stream: str, t_ns: int, **data) -> bool:
        """Check and queue one sample (flushed within `flush_every_s`). False if dropped: time not increasing,
        the recording stopped, or the sample does not fit the stream's schema (counted in `rejected`)."""
        if self.closed:
            return False
        if stream not in self.writer.files:
            raise UnknownNameError("stream", stream, self.writer.files)
        try:
            return self.writer.append(stream, t_ns, **data)
        except spd_data.EpisodeFormatError as e:
            self.rejected += 1
            if self.rejected == 1 or self.rejected % 100 == 0:
                _log.warning("recorder: rejected sample #%d: %s", self.rejected, e)
            return False

    def maybe_flush(self) -> None:
        self.writer.maybe_flush()

    def flush(self) -> None:
        self.writer.flush()

    def counts(self) -> dict[str, int]:
        return self.writer.counts()

    def close(self, complete: bool = True) -> None:
        """Flush and close every file, rewrite episode.json, then (if `complete`) write COMPLETE last."""
        self.writer.close(complete=complete)


_MESSAGE_CLASSES = {"arm": "ArmState", "hand": "HandState", "cam": "CameraFrame", "command": "JointCommand"}


def _checked(stream: str, msg):
    """The message's dataclass (`spd_hw._messages`), checked against its schema, or `MalformedMessage`."""
    from spd_hw import _messages

    kind = "cam" if stream.startswith("cam_") else stream.rsplit("_", 1)[-1]
    cls = getattr(_messages, _MESSAGE_CLASSES[kind])
    return cls.from_message(msg)


def _sample(stream: str, msg) -> tuple[int, dict]:
    """(t_ns, data) of a wire message for `stream` (the topic equals the stream name)."""
    _checked(stream, msg)  # shape, dtype (and finite commands) before anything is buffered
    f = msg.fields
    if stream == "command":
        return msg.t_ns, {"command": f["q_rad"]}
    if stream.startswith("cam_"):
        return int(f["capture_t_ns"]), {"jpeg": f["jpeg"], "publish_t_ns": msg.t_ns}
    return msg.t_ns, {k: f[k] for k in EPISODE_STREAMS[stream].datasets}


def run_recorder_node(name: str, settings: RecorderSettings, graph) -> int:
    """The recorder process (`RecorderSettings`): records `sources` from the start (`auto_start`) or from
    each press of the pedal's record button to the next."""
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
            rec.close(complete=state.get("crashed") is None)  # an exception never marks an episode COMPLETE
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
                    rejected_before = rec.rejected
                    ok = rec.append(msg.topic, t_ns, **data)
                except MalformedMessage as e:
                    node.rejects.reject(e)
                    continue
                except (KeyError, ValueError, TypeError) as e:
                    node.rejects.reject(MalformedMessage("schema", f"{msg.topic}: {e}"))
                    continue
                if not ok and rec.rejected > rejected_before:
                    node.rejects.reject(MalformedMessage("schema", f"{msg.topic}: does not fit the stream"))
        if rec is not None and not rec.closed:
            rec.maybe_flush()

    def guarded_tick() -> None:
        try:
            tick()
        except BaseException as e:
            state["crashed"] = f"{type(e).__name__}: {e}"
            _log.exception("%s: recorder tick failed; the episode stays incomplete", name)
            raise

    node.stats_hook = lambda: {
        "episodes": state["episodes"],
        "samples": state["rec"].counts() if state["rec"] is not None else {},
    }
    node.on_stop.append(stop)
    node.spin(settings.rate_hz, guarded_tick)
    node.close()
    return 0
