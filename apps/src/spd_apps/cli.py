"""The `spd` command: one entry point, one subcommand per job, each a thin composition of the libraries.

Each subcommand lives in its own module (`spd_apps/cmd_<name>.py`) exposing `add_arguments(parser)` and
`run(args) -> int`. Modules are imported only when their subcommand runs, so `spd --help` stays fast and
a missing optional dependency only breaks the command that needs it. A module may instead expose
`build_parser(prog, description)` when its flags come from a library's own parser (`spd train`), or set
`PASSTHROUGH = True` to hand its whole argument list to a library's `main(argv)` (`spd collect`).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Literal registry: subcommand -> (module, one-line help). Add a command by adding a line here.
COMMANDS: dict[str, tuple[str, str]] = {
    "calibrate": (
        "spd_apps.cmd_calibrate",
        "an operator's finger calibration: guided poses (VR hands or gloves), residuals in mm, one file each",
    ),
    "collect": ("spd_apps.cmd_collect", "VR collection in sim: the spd-vr server (headset + pedal)"),
    "teleop": (
        "spd_apps.cmd_teleop",
        "real-robot teleoperation (spd-hw process graph); --sim: hardware-in-the-loop",
    ),
    "render": (
        "spd_apps.cmd_render",
        "render the cameras (224x168 RGB + masks) of a training dataset's sim episodes",
    ),
    "data": (
        "spd_apps.cmd_data",
        "datasets: build (validate, resample, contact cuts) | stats | export | edit",
    ),
    "train": (
        "spd_apps.cmd_train",
        "pre-train a policy (spd-policy) on a training dataset or the synthetic task",
    ),
    "finetune": ("spd_apps.cmd_finetune", "fine-tune a policy from a checkpoint (--from CKPT)"),
    "deploy": (
        "spd_apps.cmd_deploy",
        "run a policy in a closed loop: in sim, on a remote server, or on the robot",
    ),
    "eval": (
        "spd_apps.cmd_eval",
        "N randomized sim trials per task scored by the task rubric: table + stage plot",
    ),
    "serve": ("spd_apps.cmd_serve", "serve a policy over a WebSocket (openpi-style msgpack numpy)"),
    "script": (
        "spd_apps.cmd_script",
        "scripted operator: demonstrations in sim through the retargeting path",
    ),
    "view": ("spd_apps.cmd_view", "browser (Viser) view of a scene, retargeting, or an episode"),
    "bench": ("spd_apps.cmd_bench", "benchmarks of a hot path: prints one JSON object"),
    "doctor": ("spd_apps.cmd_doctor", "check a collection or robot station: what works and what to fix"),
    "demo": (
        "spd_apps.cmd_demo",
        "the whole pipeline on a laptop CPU: collect, cut, render, train, eval, report",
    ),
    "experiment": (
        "spd_apps.cmd_experiment",
        "the whole study (issue 19): pre-train, fine-tune vs scratch, w/c ablation, results.md; resumable",
    ),
}

_LIBRARY_MODULES = ("spd_sim", "spd_retarget", "spd_hw", "spd_data", "spd_policy", "spd_vr", "spd_apps")


def _is_user_error(e: BaseException) -> bool:
    """Errors a user can act on: the libraries' own errors and the usual bad-input ones (no traceback)."""
    if isinstance(e, LookupError | ValueError | FileNotFoundError | PermissionError | FileExistsError):
        return True
    return type(e).__module__.split(".")[0] in _LIBRARY_MODULES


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


def command_parser(name: str) -> argparse.ArgumentParser | None:
    """The parser of `spd NAME`'s own flags, as `main` parses them; None for a command whose library parses its
    flags itself (`PASSTHROUGH`). LookupError naming the commands for an unknown NAME."""
    if name not in COMMANDS:
        raise LookupError(f"unknown command {name!r}; choose one of: {', '.join(COMMANDS)}")
    module_name, help_text = COMMANDS[name]
    module = importlib.import_module(module_name)
    if getattr(module, "PASSTHROUGH", False):
        return None
    if hasattr(module, "build_parser"):
        return module.build_parser(f"spd {name}", help_text)
    parser = argparse.ArgumentParser(
        prog=f"spd {name}",
        description=help_text + ("\n\n" + module.__doc__ if module.__doc__ else ""),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    module.add_arguments(parser)
    return parser


def _environment_defaults() -> None:
    """Defaults that must be set before torch / mujoco are imported; an explicit setting always wins.

    OMP_NUM_THREADS=1: on a shared or 2-core CPU, torch's intra-op threads oversubscribe the cores and a
    small model's training step got ~30x slower with 2 threads than with 1 (measured on the 2-core dev box
    under load); export OMP_NUM_THREADS=N on an idle many-core machine. MUJOCO_GL=egl: offscreen rendering
    without a display (`spd doctor` says which backend works here). LP_NUM_THREADS=1: Mesa's software
    EGL (llvmpipe) renders in the calling thread; with its worker threads the process segfaulted inside
    libLLVM minutes after rendering, during training (spd demo, 2-core box; spd-hw's cameras do the same).
    """
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if "torch" in sys.modules:  # imported already (in-process callers): apply it there too
        sys.modules["torch"].set_num_threads(int(os.environ["OMP_NUM_THREADS"]))
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("LP_NUM_THREADS", "1")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    _environment_defaults()
    parser = build_parser()
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        if argv and argv[0] not in ("-h", "--help"):
            parser.error(f"unknown command {argv[0]!r}; choose one of: {', '.join(COMMANDS)}")
        parser.print_help()
        return 0
    name = argv[0]
    module = importlib.import_module(COMMANDS[name][0])
    sub = command_parser(name)
    if sub is None:
        # The library parses its own flags (and --help); `args.argv` is everything after the command.
        args = argparse.Namespace(argv=argv[1:])
    else:
        args = sub.parse_args(argv[1:])
    try:
        return int(module.run(args) or 0)
    except KeyboardInterrupt:
        print(f"spd {name}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        if not _is_user_error(e):
            raise
        # Library errors name the problem and the valid choices; show them without a traceback.
        message = e.args[0] if isinstance(e, KeyError) and e.args and type(e) is KeyError else e
        print(f"spd {name}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
