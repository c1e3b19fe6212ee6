"""The `spd` command: one entry point, one subcommand per job, each a thin composition of the libraries.

Each subcommand lives in its own module (`spd_apps/cmd_<name>.py`) exposing `add_arguments(parser)` and
`run(args) -> int`. Modules are imported only when their subcommand runs, so `spd --help` stays fast and
a missing optional dependency only breaks the command that needs it.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Literal registry: subcommand -> (module, one-line help). Add a command by adding a line here.
COMMANDS: dict[str, tuple[str, str]] = {
    "view": ("spd_apps.cmd_view", "browser (Viser) view of a scene, retargeting, or an episode"),
    "bench": ("spd_apps.cmd_bench", "benchmarks of a hot path: prints one JSON object"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="spd", description="SPD: simulation pre-training of dexterous policies."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module_name)
        # Arguments are added lazily below for the chosen command only.
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        if argv and argv[0] not in ("-h", "--help"):
            parser.error(f"unknown command {argv[0]!r}; choose one of: {', '.join(COMMANDS)}")
        parser.print_help()
        return 0
    name = argv[0]
    module = importlib.import_module(COMMANDS[name][0])
    sub = argparse.ArgumentParser(prog=f"spd {name}", description=COMMANDS[name][1])
    module.add_arguments(sub)
    args = sub.parse_args(argv[1:])
    try:
        return int(module.run(args) or 0)
    except (LookupError, ValueError, FileNotFoundError, PermissionError) as e:
        # Library errors name the problem and the valid choices; show them without a traceback.
        message = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"spd {name}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
