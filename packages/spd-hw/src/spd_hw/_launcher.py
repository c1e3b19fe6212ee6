"""The launcher: starts the whole process graph from one `GraphConfig` and supervises it.

Each process runs `python -m spd_hw._node_kinds --graph <run_dir>/graph.json --name <process>`; its output goes to
`<run_dir>/<process>.log`. When a process dies while the graph runs, its `on_exit` policy applies:

    restart     start it again after `restart_backoff_s` (at most `max_restarts` times, then stop_graph)
    stop_graph  stop every process safely (below) and return
    ignore      leave it dead

Stopping is ordered: SIGTERM goes to processes by increasing `stop_order` (inputs and the leader first, so
the arms see a stale command and go safe; the arms next, which damp and disable their motors; the recorder
last, which closes its files and writes COMPLETE); a process still alive `stop_timeout_s` after its SIGTERM
gets SIGKILL. The launcher itself stops the graph on SIGINT/SIGTERM.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

from spd_hw._errors import ConfigError, UnknownNameError
from spd_hw._node_kinds import settings_type
from spd_hw._node_settings import parse_settings

_log = logging.getLogger(__name__)

ExitPolicy = Literal["restart", "stop_graph", "ignore"]
_POLICIES = ("restart", "stop_graph", "ignore")


@dataclasses.dataclass
class ProcessSpec:
    """One process of the graph. `kind` names an entry of `spd_hw._node_kinds.KINDS` (or is a command source's
    "module:function"); `params` is its settings: for a built-in kind its `spd_hw._node_settings` dataclass
    (a dict is parsed into it here, so a bad key or value fails when the graph is built, naming the key and
    the valid ones), for a command source its own JSON-able dict."""

    name: str
    kind: str
    params: Any = dataclasses.field(default_factory=dict)
    on_exit: ExitPolicy = "restart"
    max_restarts: int = 3
    stop_order: int = 1
    """SIGTERM order when the graph stops: lower first (0 inputs/leader, 1 arms/hands/cameras, 2 recorder).
    Start-up runs the other way: the recorder first, the leader last."""
    nice: int = 0
    """Scheduling niceness added at start (0..19): lower the priority of cameras and other non-real-time
    processes so the arm loops get the CPU first."""

    def __post_init__(self) -> None:
        cls = settings_type(self.kind)
        if cls is not None:
            self.params = parse_settings(cls, self.params, f"process {self.name!r} ({self.kind}) settings")


@dataclasses.dataclass
class GraphConfig:
    """The process graph. `run_dir` holds the IPC sockets, logs, stats and the graph file (short path)."""

    run_dir: str
    processes: list[ProcessSpec]
    stop_timeout_s: float = 5.0
    restart_backoff_s: float = 0.3
    env: dict[str, str] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        self.processes = [p if isinstance(p, ProcessSpec) else ProcessSpec(**p) for p in self.processes]
        names = [p.name for p in self.processes]
        if len(set(names)) != len(names):
            raise ConfigError(f"process names must be unique, got {names}")
        for p in self.processes:
            if p.on_exit not in _POLICIES:
                raise ConfigError(f"process {p.name!r}: on_exit {p.on_exit!r}; choose one of {_POLICIES}")

    def process(self, name: str) -> ProcessSpec:
        for p in self.processes:
            if p.name == name:
                return p
        raise UnknownNameError("process", name, [p.name for p in self.processes])

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=1)

    @classmethod
    def from_json(cls, text: str) -> GraphConfig:
        return cls(**json.loads(text))


@dataclasses.dataclass
class _Child:
    spec: ProcessSpec
    proc: subprocess.Popen | None = None
    restarts: int = 0
    restart_at: float | None = None
    log: object = None


class Launcher:
    """Start, supervise and stop a `GraphConfig`. `events` records (monotonic s, process, what) tuples."""

    def __init__(self, graph: GraphConfig):
        self.graph = graph
        self.run_dir = Path(graph.run_dir)
        self.children = {p.name: _Child(p) for p in graph.processes}
        self.events: list[tuple[float, str, str]] = []
        self.running = False
        self.stop_reason: str | None = None

    def _event(self, name: str, what: str) -> None:
        self.events.append((time.monotonic(), name, what))
        _log.info("launcher: %s %s", name, what)

    def start(self, ready_timeout_s: float = 60.0) -> None:
        """Start every process, one `stop_order` group at a time from the highest (recorder) to the lowest
        (leader), waiting until each process of a group is ready (its node loop runs: it wrote its stats
        file) before the next group starts. So the recorder and the followers are up before commands flow,
        and heavy start-ups (model compilation) do not starve running loops."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "graph.json").write_text(self.graph.to_json())
        self.running = True
        for order in sorted({c.spec.stop_order for c in self.children.values()}, reverse=True):
            group = [c for c in self.children.values() if c.spec.stop_order == order]
            for child in group:
                self._stats_path(child).unlink(missing_ok=True)
                self._spawn(child)
            t_end = time.monotonic() + ready_timeout_s
            while time.monotonic() < t_end and not all(self._ready(c) for c in group):
                time.sleep(0.02)
            for c in group:
                if not self._ready(c):
                    self._event(c.spec.name, f"not ready after {ready_timeout_s} s")
            self.poll()
            if not self.running:
                return

    def _stats_path(self, child: _Child) -> Path:
        return self.run_dir / f"{child.spec.name}.stats.json"

    def _ready(self, child: _Child) -> bool:
        return child.proc is None or child.proc.poll() is not None or self._stats_path(child).exists()

    def _spawn(self, child: _Child) -> None:
        env = {**os.environ, **self.graph.env}
        env.setdefault("PYTHONUNBUFFERED", "1")
        cmd = [sys.executable, "-m", "spd_hw._node_kinds", "--graph", str(self.run_dir / "graph.json")]
        cmd += ["--name", child.spec.name]
        log = open(self.run_dir / f"{child.spec.name}.log", "ab")  # noqa: SIM115 - closed in _reap
        child.log = log
        child.proc = subprocess.Popen(
            cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )
        child.restart_at = None
        self._event(child.spec.name, f"started pid {child.proc.pid}")

    def pid(self, name: str) -> int | None:
        child = self.children[name]
        return child.proc.pid if child.proc and child.proc.poll() is None else None

    def send_signal(self, name: str, sig: int) -> None:
        """Send `sig` to one process (fault injection, tests)."""
        child = self.children[name]
        if child.proc and child.proc.poll() is None:
            child.proc.send_signal(sig)
            self._event(name, f"sent {signal.Signals(sig).name}")

    def poll(self) -> None:
        """Apply exit policies to processes that died; start due restarts."""
        if not self.running:
            return
        now = time.monotonic()
        for child in self.children.values():
            if child.proc is not None and child.proc.poll() is not None:
                rc = child.proc.returncode
                self._reap(child)
                self._event(child.spec.name, f"exited rc={rc}")
                policy = child.spec.on_exit
                if policy == "restart" and child.restarts >= child.spec.max_restarts:
                    self._event(child.spec.name, f"exceeded {child.spec.max_restarts} restarts")
                    policy = "stop_graph"
                if policy == "restart":
                    child.restarts += 1
                    child.restart_at = now + self.graph.restart_backoff_s
                elif policy == "stop_graph":
                    self.stop(f"{child.spec.name} exited rc={rc}")
                    return
            if child.restart_at is not None and now >= child.restart_at:
                self._spawn(child)

    def _reap(self, child: _Child) -> None:
        child.proc = None
        if child.log is not None:
            child.log.close()  # type: ignore[attr-defined]
            child.log = None

    def run(self, duration_s: float | None = None, should_stop: Callable[[], bool] | None = None) -> None:
        """Start (if needed) and supervise until `duration_s` passed, `should_stop()`, a signal or a stop."""
        stop_flag = {"sig": None}

        def handler(signum, _frame):
            stop_flag["sig"] = signum

        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            if not self.running:
                self.start()
            t_end = None if duration_s is None else time.monotonic() + duration_s
            while self.running:
                self.poll()
                if stop_flag["sig"] is not None:
                    self.stop(f"launcher got {signal.Signals(stop_flag['sig']).name}")
                elif t_end is not None and time.monotonic() >= t_end:
                    self.stop("duration reached")
                elif should_stop is not None and should_stop():
                    self.stop("asked to stop")
                time.sleep(0.02)
        finally:
            if self.running:
                self.stop("launcher exiting")
            for s, h in old.items():
                signal.signal(s, h)

    def stop(self, reason: str) -> None:
        """Stop every process, in `stop_order` groups; SIGKILL what outlives `stop_timeout_s`."""
        if not self.running:
            return
        self.running = False
        self.stop_reason = reason
        self._event("graph", f"stopping: {reason}")
        orders = sorted({c.spec.stop_order for c in self.children.values()})
        for order in orders:
            group = [c for c in self.children.values() if c.spec.stop_order == order and c.proc is not None]
            for c in group:
                if c.proc.poll() is None:
                    c.proc.send_signal(signal.SIGTERM)
            deadline = time.monotonic() + self.graph.stop_timeout_s
            for c in group:
                try:
                    c.proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    c.proc.kill()
                    c.proc.wait()
                    self._event(c.spec.name, "killed after stop timeout")
                self._event(c.spec.name, f"stopped rc={c.proc.returncode}")
                self._reap(c)


def main(argv: list[str] | None = None) -> int:
    """`python -m spd_hw._launcher GRAPH.json [--duration-s S]`: run any graph file until Ctrl-C."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m spd_hw._launcher", description=main.__doc__)
    parser.add_argument("graph", type=Path)
    parser.add_argument("--duration-s", type=float, default=None)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    launcher = Launcher(GraphConfig.from_json(args.graph.read_text()))
    launcher.run(duration_s=args.duration_s)
    print(json.dumps({"stop_reason": launcher.stop_reason}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
