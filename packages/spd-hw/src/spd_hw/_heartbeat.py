"""A heartbeat node: publishes its tick count on topic `heartbeat` at a fixed rate.

Useful as a liveness signal in a graph and to exercise the launcher (`HeartbeatSettings`: `rate_hz`,
`exit_after_ticks` to make it exit on purpose with `exit_code`)."""

from __future__ import annotations

import numpy as np

from spd_hw._launcher import GraphConfig
from spd_hw._node import Node
from spd_hw._node_settings import HeartbeatSettings


def run_heartbeat_node(name: str, settings: HeartbeatSettings, graph: GraphConfig) -> int:
    node = Node.for_process(name, graph.run_dir)
    count = np.zeros((), np.int64)

    def tick() -> None:
        count[...] = count + 1
        node.publish("heartbeat", {"count": count})

    node.spin(settings.rate_hz, tick, max_ticks=settings.exit_after_ticks)
    node.close()
    return settings.exit_code if settings.exit_after_ticks else 0
