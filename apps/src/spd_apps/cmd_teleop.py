"""`spd teleop ...`: teleoperation through spd-hw's process graph.

spd teleop --sim --duration-s 10 --out episodes/   the whole graph against the hardware-in-the-loop sim
                                                   (emulated DM motors on virtual CAN, sim hands,
                                                   rendered cameras, recorder); flags: `spd teleop --sim --help`
spd teleop --graph station.json                    the real station (spd-hw's real-robot launcher)
"""

from __future__ import annotations

import argparse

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
        i = argv.index("--graph")
        argv = [*argv[i + 1 : i + 2], *argv[:i], *argv[i + 2 :]]
    return run_passthrough("spd-hw", REAL, "the real-robot teleop graph launcher", argv)
