"""`spd teleop ...`: teleoperation through spd-hw's process graph.

spd teleop --sim --duration-s 10 --out episodes/   the whole graph against the hardware-in-the-loop sim
                                                   (emulated DM motors on virtual CAN, sim hands,
                                                   rendered cameras, recorder); flags: `spd teleop --sim --help`
spd teleop --graph station.json                    the real station (spd-hw's real-robot launcher)
spd teleop --graph station.json --operator ana     ... with ana's finger calibration in the leader

`--operator NAME [--operators-dir DIR]` loads NAME's calibration (`spd calibrate --operator NAME`; a missing
one is an error naming the known operators; `nominal`: the nominal map) into the leader's
`operator_calibration` setting, and the recorder's episode metadata records its sha256 and version. With
`--sim`, spd-hw's `spd teleop --sim` takes the same flags.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from spd_apps.passthrough import run_passthrough

SIM = [("spd_hw._teleop", "main")]
REAL = [("spd_hw._launcher", "main")]
PASSTHROUGH = True


def run(args: argparse.Namespace) -> int:
    argv = list(args.argv)
    if argv in ([], ["-h"], ["--help"]):
        print(__doc__)
        return 0
    if "--sim" in argv:
        argv.remove("--sim")
        return run_passthrough("spd-hw", SIM, "the hardware-in-the-loop teleop graph", argv)
    if "--graph" in argv:  # spd-hw's launcher takes the graph file as its first argument
        operator, operators_dir = _pop(argv, "--operator"), _pop(argv, "--operators-dir")
        i = argv.index("--graph")
        graph = argv[i + 1 : i + 2]
        if operator is not None and graph:
            graph = [str(graph_with_operator(Path(graph[0]), operator, operators_dir))]
        argv = [*graph, *argv[:i], *argv[i + 2 :]]
    return run_passthrough("spd-hw", REAL, "the real-robot teleop graph launcher", argv)


def _pop(argv: list[str], flag: str) -> str | None:
    """Remove `flag VALUE` from argv; return VALUE (None when absent)."""
    if flag not in argv:
        return None
    i = argv.index(flag)
    if i + 1 >= len(argv):
        raise ValueError(f"{flag} needs a value")
    value = argv[i + 1]
    del argv[i : i + 2]
    return value


def graph_with_operator(graph_path: Path, operator: str, operators_dir: str | None = None) -> Path:
    """A copy of the graph file whose leader loads `operator`'s calibration and whose recorder records it
    (its sha256 and version in the episode metadata); written to a new temp folder, the original untouched."""
    from spd_retarget import NOMINAL_OPERATOR, load_operator_calibration

    calibration = load_operator_calibration(operator, operators_dir)
    data = json.loads(graph_path.read_text())
    leaders = [p for p in data["processes"] if p["kind"] == "leader"]
    if not leaders:
        raise ValueError(f"{graph_path} has no leader process to load an operator calibration into")
    for p in leaders:
        p["params"]["operator_calibration"] = None if operator == NOMINAL_OPERATOR else str(calibration.path)
    for p in data["processes"]:
        if p["kind"] == "recorder":
            meta = p["params"].setdefault("metadata", {})
            meta["operator"] = operator
            meta.setdefault("calibration", {})["hands"] = calibration.provenance()
    out = Path(tempfile.mkdtemp(prefix="spd-teleop-")) / graph_path.name
    out.write_text(json.dumps(data, indent=1))
    return out
