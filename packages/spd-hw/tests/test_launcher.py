import json
import signal
import subprocess
import sys
import time

import pytest

from spd_hw._errors import ConfigError, UnknownNameError
from spd_hw._launcher import GraphConfig, Launcher, ProcessSpec
from spd_hw._node_kinds import entry


def test_a_killed_process_is_restarted(tmp_path, wait_until):
    graph = GraphConfig(
        str(tmp_path), [ProcessSpec("hb", "heartbeat", {"rate_hz": 50})], restart_backoff_s=0.1
    )
    launcher = Launcher(graph)
    launcher.start()
    try:
        assert wait_until(lambda: (tmp_path / "hb.stats.json").exists())
        pid = launcher.pid("hb")
        launcher.send_signal("hb", signal.SIGKILL)
        assert wait_until(lambda: (launcher.poll(), launcher.pid("hb"))[1] not in (None, pid))
        assert launcher.children["hb"].restarts == 1
    finally:
        launcher.stop("test over")
    assert any("exited rc=-9" in e[2] for e in launcher.events)


def test_a_stop_graph_process_that_dies_stops_everything(tmp_path):
    graph = GraphConfig(
        str(tmp_path),
        [
            ProcessSpec(
                "quitter",
                "heartbeat",
                {"rate_hz": 50, "exit_after_ticks": 20, "exit_code": 3},
                on_exit="stop_graph",
            ),
            ProcessSpec("other", "heartbeat", {"rate_hz": 50}),
        ],
    )
    launcher = Launcher(graph)
    launcher.run(duration_s=60)
    assert launcher.stop_reason == "quitter exited rc=3"
    assert launcher.pid("other") is None
    # The other node got SIGTERM and shut down cleanly (exit 0, stats written by its stop path).
    assert any(e[1] == "other" and e[2] == "stopped rc=0" for e in launcher.events)


def test_too_many_restarts_stop_the_graph(tmp_path):
    graph = GraphConfig(
        str(tmp_path),
        [
            ProcessSpec(
                "flaky", "heartbeat", {"rate_hz": 50, "exit_after_ticks": 1, "exit_code": 1}, max_restarts=1
            )
        ],
        restart_backoff_s=0.05,
    )
    launcher = Launcher(graph)
    launcher.run(duration_s=60)
    assert launcher.stop_reason == "flaky exited rc=1"
    assert launcher.children["flaky"].restarts == 1


def test_launcher_stops_the_graph_on_sigterm(tmp_path, wait_until):
    graph = GraphConfig(str(tmp_path), [ProcessSpec("hb", "heartbeat", {"rate_hz": 20})])
    (tmp_path / "g.json").write_text(graph.to_json())
    code = (
        "import sys; from spd_hw._launcher import GraphConfig, Launcher;"
        "g = GraphConfig.from_json(open(sys.argv[1]).read()); l = Launcher(g); l.run(); print(l.stop_reason)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "g.json")], stdout=subprocess.PIPE)
    # Generous waits: starting two interpreters (launcher + node) took ~25 s on a loaded 2-core box.
    assert wait_until(lambda: (tmp_path / "hb.stats.json").exists(), timeout_s=120.0)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0 and b"SIGTERM" in out
    stats = json.loads((tmp_path / "hb.stats.json").read_text())
    assert stats["loop"]["ticks"] > 0


def test_unknown_kinds_and_policies_name_the_valid_choices():
    with pytest.raises(UnknownNameError, match="heartbeat"):
        entry("nope")
    with pytest.raises(ConfigError, match="stop_graph"):
        GraphConfig("/tmp", [ProcessSpec("a", "heartbeat", on_exit="explode")])
    with pytest.raises(ConfigError, match="unique"):
        GraphConfig("/tmp", [ProcessSpec("a", "heartbeat"), ProcessSpec("a", "heartbeat")])


def test_the_robot_graph_is_one_config_that_round_trips_through_json(tmp_path):
    from spd_hw._node_kinds import KINDS
    from spd_hw._teleop import RobotTeleopConfig, build_robot_graph

    graph = build_robot_graph(RobotTeleopConfig(), tmp_path / "episodes", str(tmp_path))
    back = GraphConfig.from_json(graph.to_json())
    assert [p.name for p in back.processes] == [p.name for p in graph.processes]
    assert all(p.kind in KINDS for p in back.processes)
    arms = [p for p in back.processes if p.kind == "arm"]
    assert [a.params.can_channel for a in arms] == ["can0", "can1"] and all(
        a.on_exit == "stop_graph" for a in arms
    )
    assert back.process("recorder").params.pedal == "pedal"


def test_the_launcher_cli_runs_a_graph_file(tmp_path):
    graph = GraphConfig(str(tmp_path), [ProcessSpec("hb", "heartbeat", {"rate_hz": 20})])
    (tmp_path / "g.json").write_text(graph.to_json())
    out = subprocess.run(
        [sys.executable, "-m", "spd_hw._launcher", str(tmp_path / "g.json"), "--duration-s", "1"],
        capture_output=True,
        timeout=60,
    )
    assert out.returncode == 0 and b"duration reached" in out.stdout
    assert json.loads((tmp_path / "hb.stats.json").read_text())["loop"]["ticks"] > 0


def test_a_subscriber_keeps_receiving_from_a_restarted_publisher(tmp_path, wait_until):
    from spd_hw._node import Node

    graph = GraphConfig(
        str(tmp_path), [ProcessSpec("hb", "heartbeat", {"rate_hz": 50})], restart_backoff_s=0.1
    )
    launcher = Launcher(graph)
    launcher.start()
    sub = Node("probe", tmp_path).subscribe("hb", ["heartbeat"], mode="all")
    try:
        assert wait_until(lambda: len(sub.poll(10)) > 0)
        first_pid = launcher.pid("hb")
        t_kill = time.monotonic_ns()
        launcher.send_signal("hb", signal.SIGKILL)
        assert wait_until(lambda: (launcher.poll(), launcher.pid("hb"))[1] not in (None, first_pid))
        sub.poll()
        # The restarted process binds the same IPC path; ZeroMQ reconnects the existing SUB socket.
        got = []
        assert wait_until(lambda: got.extend(sub.poll(10)) or any(m.t_ns > t_kill for m in got))
    finally:
        launcher.stop("test over")
        sub.close()
