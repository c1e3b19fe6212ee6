import json
import signal
import subprocess
import sys
import time

import pytest

from spd_hw.errors import ConfigError, UnknownNameError
from spd_hw.launcher import GraphConfig, Launcher, ProcessSpec
from spd_hw.nodes import entry


def _wait_for(pred, timeout_s=20.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_a_killed_process_is_restarted(tmp_path):
    graph = GraphConfig(
        str(tmp_path), [ProcessSpec("hb", "heartbeat", {"rate_hz": 50})], restart_backoff_s=0.1
    )
    launcher = Launcher(graph)
    launcher.start()
    try:
        assert _wait_for(lambda: (tmp_path / "hb.stats.json").exists())
        pid = launcher.pid("hb")
        launcher.send_signal("hb", signal.SIGKILL)
        assert _wait_for(lambda: (launcher.poll(), launcher.pid("hb"))[1] not in (None, pid))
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


def test_launcher_stops_the_graph_on_sigterm(tmp_path):
    graph = GraphConfig(str(tmp_path), [ProcessSpec("hb", "heartbeat", {"rate_hz": 20})])
    (tmp_path / "g.json").write_text(graph.to_json())
    code = (
        "import sys; from spd_hw.launcher import GraphConfig, Launcher;"
        "g = GraphConfig.from_json(open(sys.argv[1]).read()); l = Launcher(g); l.run(); print(l.stop_reason)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "g.json")], stdout=subprocess.PIPE)
    assert _wait_for(lambda: (tmp_path / "hb.stats.json").exists())
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=30)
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
