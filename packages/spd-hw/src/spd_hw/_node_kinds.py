"""The node kinds of the graph (a literal registry kind -> entry function and settings type) and the process
entry point that runs one node.

A built-in kind's entry has the signature `run(name: str, settings: <its settings dataclass>, graph:
GraphConfig) -> int` and builds a `spd_hw._node.Node`. A process kind may also be an importable
`"module:function"` (a pluggable command source from another package, `spd_hw._command_source`); it gets its
`params` dict as they are. `python -m spd_hw._node_kinds --graph G --name N` runs process N of graph file G.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from pathlib import Path

from spd_hw import _node_settings as s
from spd_hw._errors import UnknownNameError

KINDS: dict[str, tuple[str, type]] = {
    "arm": ("spd_hw._arm_node:run_arm_node", s.ArmSettings),
    "hand": ("spd_hw._hand:run_hand_node", s.HandSettings),
    "camera": ("spd_hw._camera:run_camera_node", s.CameraSettings),
    "leader": ("spd_hw._leader:run_leader_node", s.LeaderSettings),
    "operator_replay": ("spd_hw._operator_replay:run_operator_replay_node", s.OperatorReplaySettings),
    "webxr": ("spd_hw._webxr:run_webxr_node", s.WebxrSettings),
    "pedal": ("spd_hw._pedal:run_pedal_node", s.PedalSettings),
    "recorder": ("spd_hw._recorder:run_recorder_node", s.RecorderSettings),
    "heartbeat": ("spd_hw._heartbeat:run_heartbeat_node", s.HeartbeatSettings),
    "glove": ("spd_hw._glove:run_glove_node", s.GloveSettings),
}


def settings_type(kind: str) -> type | None:
    """The settings dataclass of built-in kind `kind`; None for a "module:function" kind (own params)."""
    if kind in KINDS:
        return KINDS[kind][1]
    if ":" in kind:
        return None
    raise UnknownNameError("process kind", kind, KINDS)


def entry(kind: str):
    """The entry function of process kind `kind` (a `KINDS` name, or an importable "module:function")."""
    if settings_type(kind) is None:
        from spd_hw._command_source import resolve_entry

        return resolve_entry(kind)
    module, func = KINDS[kind][0].split(":")
    return getattr(importlib.import_module(module), func)


def main(argv: list[str] | None = None) -> int:
    from spd_hw._launcher import GraphConfig

    parser = argparse.ArgumentParser(prog="python -m spd_hw._node_kinds", description=__doc__)
    parser.add_argument("--graph", required=True, type=Path)
    parser.add_argument("--name", required=True)
    args = parser.parse_args(argv)
    graph = GraphConfig.from_json(args.graph.read_text())
    spec = graph.process(args.name)
    logging.basicConfig(
        level=os.environ.get("SPD_HW_LOG", "INFO"),
        format=f"%(asctime)s {spec.name} %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    if spec.nice > 0:
        os.nice(min(spec.nice, 19))
    return int(entry(spec.kind)(spec.name, spec.params, graph) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
