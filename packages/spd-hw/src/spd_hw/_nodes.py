"""The process kinds of the graph: a literal registry kind -> "module:function", and the process entry point.

A process kind may also be an importable `"module:function"` itself (a pluggable command source from another
package, `spd_hw._command_source`). Each entry function has the signature `run(name: str, params: dict, graph: GraphConfig) -> int` and builds a
`spd_hw._node.Node`. `python -m spd_hw._nodes --graph G --name N` runs process N of graph file G.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from pathlib import Path

from spd_hw._errors import UnknownNameError
from spd_hw._launcher import GraphConfig

KINDS: dict[str, str] = {
    "arm": "spd_hw._arm_node:run_arm_node",
    "hand": "spd_hw._hand:run_hand_node",
    "camera": "spd_hw._camera:run_camera_node",
    "leader": "spd_hw._leader:run_leader_node",
    "operator_replay": "spd_hw._operator_replay:run_operator_replay_node",
    "webxr": "spd_hw._webxr:run_webxr_node",
    "pedal": "spd_hw._pedal:run_pedal_node",
    "recorder": "spd_hw._recorder:run_recorder_node",
    "heartbeat": "spd_hw._heartbeat:run_heartbeat_node",
    "glove": "spd_hw._glove:run_glove_node",
}


def entry(kind: str):
    """The entry function of process kind `kind` (a `KINDS` name, or an importable "module:function")."""
    if kind not in KINDS and ":" in kind:
        from spd_hw._command_source import resolve_entry

        return resolve_entry(kind)
    if kind not in KINDS:
        raise UnknownNameError("process kind", kind, KINDS)
    module, func = KINDS[kind].split(":")
    return getattr(importlib.import_module(module), func)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m spd_hw._nodes", description=__doc__)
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
