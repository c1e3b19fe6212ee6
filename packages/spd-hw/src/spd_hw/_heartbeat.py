"""A heartbeat node: publishes its tick count on topic `heartbeat` at a fixed rate.

Useful as a liveness signal in a graph and to exercise the launcher (params: `rate_hz`, `exit_after_ticks`
to make it exit on purpose with `exit_code`)."""

from __future__ import annotations

import numpy as np

from spd_hw._launcher import GraphConfig
from spd_hw._node import Node


def run_heartbeat_node(name: str, params: dict, graph: GraphConfig) -> int:
    node = Node(name, graph.run_dir)
    node.install_signal_handlers()
    node.bind()
    count = np.zeros((), np.int64)

    def tick() -> None:
        count[...] = count + 1
        node.publish("heartbeat", {"count": count})

    node.spin(float(params.get("rate_hz", 60.0)), tick, max_ticks=params.get("exit_after_ticks"))
    node.close()
    return int(params.get("exit_code", 0)) if params.get("exit_after_ticks") else 0
