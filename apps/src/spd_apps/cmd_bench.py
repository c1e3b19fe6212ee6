"""`spd bench AREA --json`: run one package's benchmark and print one JSON object.

Each library owns its benchmark and exports it as `spd_<area>.run_bench(argv: list[str]) -> dict`; this command only
dispatches and prints, so the numbers and their units are defined next to the code they measure.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

# Literal registry: area -> the package whose front door exports `run_bench(argv) -> dict`.
AREAS: dict[str, str] = {
    "sim": "spd_sim",
    "retarget": "spd_retarget",
    "hw": "spd_hw",
    "data": "spd_data",
    "policy": "spd_policy",
    "vr": "spd_vr",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("area", choices=sorted(AREAS), help="which hot path to measure")
    parser.add_argument("--json", action="store_true", help="print only the JSON object (no progress)")
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="options passed to the area's benchmark")


def run(args: argparse.Namespace) -> int:
    module = importlib.import_module(AREAS[args.area])
    rest = list(args.rest)
    if "--json" in rest:  # `spd bench AREA --json`: argparse's REMAINDER swallows flags after AREA
        rest.remove("--json")
        args.json = True
    if args.json:
        rest.append("--quiet")
    result = module.run_bench(rest)
    json.dump(result, sys.stdout, indent=None if args.json else 2)
    sys.stdout.write("\n")
    return 0
