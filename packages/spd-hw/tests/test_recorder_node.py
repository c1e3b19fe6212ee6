"""The recorder process, started and stopped by the pedal's record button (real processes, real IPC)."""

import json
import time

import numpy as np

from spd_hw._launcher import GraphConfig, Launcher, ProcessSpec
from spd_hw._messages import JointCommand, PedalState
from spd_hw._node import Node


def test_the_pedal_starts_and_stops_episodes(tmp_path, wait_until):
    run_dir, root = tmp_path / "run", tmp_path / "episodes"
    run_dir.mkdir()
    ctrl = Node("ctrl", run_dir)
    ctrl.bind()
    graph = GraphConfig(
        str(run_dir),
        [
            ProcessSpec(
                "recorder",
                "recorder",
                {
                    "root": str(root),
                    "sources": {"command": "ctrl"},
                    "pedal": "ctrl",
                    "min_free_bytes": 0,
                    "metadata": {"operator": "test", "task": "pedal"},
                },
            )
        ],
    )
    launcher = Launcher(graph)
    launcher.start()

    def pedal(pressed):
        ctrl.publish_msg(PedalState(np.array([pressed, 0, 0], np.uint8)))

    try:
        for _ in range(20):  # idle: nothing recorded
            pedal(0)
            ctrl.publish_msg(JointCommand(np.zeros(56)))
            time.sleep(0.02)
        assert not root.exists() or not any(root.iterdir())
        assert wait_until(lambda: (pedal(1), root.exists() and any(root.iterdir()))[1])  # press: start
        for i in range(60):
            pedal(0 if i > 5 else 1)
            ctrl.publish_msg(JointCommand(np.full(56, float(i))))
            time.sleep(1 / 60)
        for _ in range(10):
            pedal(1)  # press again: stop
            time.sleep(0.02)
        ep = next(root.iterdir())
        assert wait_until(lambda: (ep / "COMPLETE").exists())
    finally:
        launcher.stop("test over")
        ctrl.close()
    meta = json.loads((ep / "episode.json").read_text())
    assert meta["task"] == "pedal" and meta["samples"]["command"] > 30
    assert [p.name for p in root.iterdir()] == [ep.name]
