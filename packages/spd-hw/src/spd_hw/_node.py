"""The node runtime: one single-purpose process with a ZeroMQ publisher, subscriptions and a fixed-rate loop.

Endpoints: node `name` publishes on `ipc://<run_dir>/<name>.ipc` (PUB, bound); subscribers connect to the
publisher's endpoint by node name. IPC only: nothing binds a network address.

Subscriptions are latest-value-wins by default: each `poll()` drains every queued message and keeps only the
newest per topic (bounded queue, older ones dropped), so a slow follower never works through a FIFO
backlog of stale commands. (ZMQ_CONFLATE cannot be used: it breaks multipart messages.) The recorder uses
`mode="all"` to receive every sample.

SIGINT and SIGTERM set `stop_requested`; the loop finishes its tick, the node's `on_stop` hooks run (an arm
goes safe, the recorder closes its files) and the process exits 0.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Literal, TypeVar

import zmq

from spd_hw import _wire as wire
from spd_hw._errors import ConfigError, MalformedMessage
from spd_hw._rate_loop import LoopStats, RateLoop

_log = logging.getLogger(__name__)
T = TypeVar("T")

LATEST_RCVHWM = 1000
"""Bound of a latest-value subscription's queue. ZeroMQ drops the *newest* messages when a queue is full, so
the bound is generous (seconds of commands) and every tick drains the queue completely, keeping only the
newest valid message per topic. A message that is old by its header time is caught by the reader's staleness
check (the arm watchdog judges the command's header `t_ns`)."""
ALL_RCVHWM = 100_000


def endpoint(run_dir: str | os.PathLike, node_name: str) -> str:
    """The IPC endpoint node `node_name` publishes on."""
    path = Path(run_dir) / f"{node_name}.ipc"
    if len(str(path)) > 100:  # sun_path is 108 bytes on Linux
        raise ConfigError(f"IPC socket path too long ({len(str(path))} > 100 chars): {path}")
    return f"ipc://{path}"


class Subscription:
    """A SUB socket connected to one publisher, filtered to `topics`."""

    def __init__(
        self,
        ctx: zmq.Context,
        address: str,
        topics: Sequence[str],
        mode: Literal["latest", "all"] = "latest",
        rejects: wire.RejectCounter | None = None,
    ):
        if mode not in ("latest", "all"):
            raise ConfigError(f"subscription mode {mode!r}; choose 'latest' or 'all'")
        self.mode = mode
        self.topics = frozenset(topics)
        self.rejects = rejects or wire.RejectCounter(address)
        self.sock = ctx.socket(zmq.SUB)
        self.sock.setsockopt(zmq.RCVHWM, LATEST_RCVHWM if mode == "latest" else ALL_RCVHWM)
        self.sock.setsockopt(zmq.LINGER, 0)
        for t in topics:
            self.sock.setsockopt(zmq.SUBSCRIBE, t.encode())
        self.sock.connect(address)
        self.latest: dict[str, wire.Message] = {}
        self.received = 0

    def poll(self, timeout_ms: int = 0) -> list[wire.Message]:
        """Drain the socket and return the new messages, oldest first.

        Every queued message is decoded (so every malformed one is counted); `latest` mode then returns
        only the newest valid message per topic (older ones are dropped), `all` mode returns all of them.
        The newest valid message per topic is kept in `self.latest`.
        """
        if timeout_ms and not self.sock.poll(timeout_ms):
            return []
        out: list[wire.Message] = []
        while True:
            try:
                frames = self.sock.recv_multipart(zmq.NOBLOCK, copy=False)
            except zmq.Again:
                break
            self.received += 1
            msg = self._decode(frames)
            if msg is not None:
                out.append(msg)
        for msg in out:
            self.latest[msg.topic] = msg
        if self.mode == "latest":
            return [m for m in out if self.latest[m.topic] is m]
        return out

    def _decode(self, frames: list) -> wire.Message | None:
        try:
            msg = wire.decode(frames)
        except MalformedMessage as e:
            self.rejects.reject(e)
            return None
        return msg if msg.topic in self.topics else None

    def get(self, topic: str, cls: Callable[..., T] | type[T]) -> tuple[T, int] | None:
        """The newest message on `topic` decoded as message class `cls` with its `t_ns`, or None."""
        msg = self.latest.get(topic)
        if msg is None:
            return None
        try:
            return cls.from_message(msg), msg.t_ns  # type: ignore[union-attr]
        except MalformedMessage as e:
            self.rejects.reject(e)
            del self.latest[topic]
            return None

    def close(self) -> None:
        self.sock.close(0)


class Node:
    """One process of the graph. Publish with `publish`, subscribe with `subscribe`, loop with `spin`."""

    def __init__(self, name: str, run_dir: str | os.PathLike, ctx: zmq.Context | None = None):
        self.name = name
        self.run_dir = Path(run_dir)
        self.ctx = ctx or zmq.Context.instance()
        self.rejects = wire.RejectCounter(name)
        self._pub: zmq.Socket | None = None
        self._seq: dict[str, int] = {}
        self._subs: list[Subscription] = []
        self.stop_requested = False
        self.on_stop: list[Callable[[], None]] = []
        self.loop: RateLoop | None = None
        self._last_stats_ns = 0

    @classmethod
    def for_process(cls, name: str, run_dir: str | os.PathLike) -> Node:
        """The node of one graph process: SIGINT/SIGTERM handlers installed, publisher bound."""
        node = cls(name, run_dir)
        node.install_signal_handlers()
        node.bind()
        return node

    @property
    def address(self) -> str:
        return endpoint(self.run_dir, self.name)

    def _publisher(self) -> zmq.Socket:
        if self._pub is None:
            self._pub = self.ctx.socket(zmq.PUB)
            self._pub.setsockopt(zmq.SNDHWM, 1000)
            self._pub.setsockopt(zmq.LINGER, 200)
            path = self.address[len("ipc://") :]
            if os.path.exists(path):  # stale socket of a previous run of this node
                os.unlink(path)
            self._pub.bind(self.address)
        return self._pub

    def bind(self) -> None:
        """Bind the publisher now (subscribers may connect before the first message)."""
        self._publisher()

    def publish(self, topic: str, fields: dict, t_ns: int | None = None) -> int:
        """Publish `fields` (name -> array) on `topic`; never blocks (PUB drops for slow subscribers)."""
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        frames = wire.encode(topic, seq, time.monotonic_ns() if t_ns is None else t_ns, fields)
        with contextlib.suppress(zmq.Again):
            self._publisher().send_multipart(frames, zmq.NOBLOCK, copy=False)
        return seq

    def publish_msg(self, msg, topic: str | None = None, t_ns: int | None = None) -> int:
        """Publish a `spd_hw._messages` dataclass on its topic (or `topic`)."""
        return self.publish(topic or msg.TOPIC, msg.to_fields(), t_ns)

    def subscribe(
        self, publisher: str, topics: Sequence[str], mode: Literal["latest", "all"] = "latest"
    ) -> Subscription:
        sub = Subscription(self.ctx, endpoint(self.run_dir, publisher), topics, mode, self.rejects)
        self._subs.append(sub)
        return sub

    def install_signal_handlers(self) -> None:
        def handler(signum, _frame):
            _log.info("%s: %s, stopping", self.name, signal.Signals(signum).name)
            self.stop_requested = True

        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)

    def spin(self, rate_hz: float, tick: Callable[[], None], max_ticks: int | None = None) -> LoopStats:
        """Run `tick` at `rate_hz` until stopped; then run `on_stop` hooks and write the final stats."""
        self.loop = RateLoop(rate_hz)

        def wrapped() -> None:
            tick()
            now = time.monotonic_ns()
            if now - self._last_stats_ns > 1_000_000_000:
                self._last_stats_ns = now
                self.write_stats()

        self.write_stats()  # also the launcher's "ready" signal
        try:
            self.loop.run(wrapped, lambda: self.stop_requested, max_ticks)
        finally:
            for hook in self.on_stop:
                try:
                    hook()
                except Exception:
                    _log.exception("%s: stop hook failed", self.name)
            self.write_stats()
        return self.loop.stats()

    def write_stats(self, extra: dict | None = None) -> None:
        """Write `<run_dir>/<name>.stats.json`: loop stats and rejected-message counts (atomic replace)."""
        stats = {"node": self.name, "pid": os.getpid(), "rejects": dict(self.rejects.counts)}
        if self.loop is not None:
            stats["loop"] = self.loop.stats().as_dict()
        stats.update(self.extra_stats())
        if extra:
            stats.update(extra)
        path = self.run_dir / f"{self.name}.stats.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(stats))
        os.replace(tmp, path)

    def extra_stats(self) -> dict:
        """Override point: more numbers for the stats file (set `self.stats_hook`)."""
        hook = getattr(self, "stats_hook", None)
        return hook() if hook else {}

    def close(self) -> None:
        for s in self._subs:
            s.close()
        if self._pub is not None:
            self._pub.close()
            self._pub = None
