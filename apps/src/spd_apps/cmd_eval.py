"""`spd eval`: N closed-loop sim trials per task from randomized placements, scored by the task rubric.

    spd eval runs/demo/policy --task jenga_tower_extract --trials 20 --out runs/eval
    spd eval --policy trained=runs/a --policy untrained=runs/b --task jenga_tower_extract --out runs/eval

Writes `eval.csv`, `eval.md` (one row per policy and task: success rate, mean score, fraction of trials
reaching each stage) and `stages.png` (the fraction of trials reaching each stage, one bar per policy).
Trial i uses seed `--seed + i` of the task registry, the same for every policy.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from spd_apps.cmd_deploy import add_policy_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_policy_arguments(parser)
    parser.add_argument(
        "--policy",
        action="append",
        default=[],
        metavar="NAME=CKPT",
        help="a named policy to compare (repeatable)",
    )
    parser.add_argument(
        "--task",
        action="append",
        default=None,
        help="task to evaluate (repeatable; default jenga_tower_extract)",
    )
    parser.add_argument("--trials", type=int, default=20, help="trials per task and policy (default 20)")
    parser.add_argument(
        "--seed",
        type=int,
        default=1000,
        help="seed of trial 0 (default 1000: unseen by `spd script`'s defaults)",
    )
    parser.add_argument("--duration-s", type=float, default=8.0, help="trial length [s] (default 8)")
    parser.add_argument("--out", default="runs/eval", help="folder for eval.csv, eval.md, stages.png")
    parser.add_argument("--record", action="store_true", help="record every trial under OUT/rollouts/")
    parser.add_argument("--quiet", action="store_true", help="only the table")


def evaluate(
    policies: dict[str, object],
    tasks: list[str],
    trials: int,
    seed: int,
    duration_s: float,
    out: Path,
    record: bool,
    quiet: bool,
):
    """spd-vr's `evaluate_policies` with the default joint-speed clamp, printing a line per trial unless `quiet`."""
    from spd_hw import JointSpeedClamp
    from spd_vr import EvalConfig, evaluate_policies

    def progress(done: int, total: int, name: str, r) -> None:
        if not quiet:
            print(
                f"[{done}/{total}] {name} {r.task} seed {r.seed}: best {r.stages_reached}/{r.max_score} ({r.wall_s:.1f} s)",
                flush=True,
            )

    config = EvalConfig(trials=trials, seed=seed, duration_s=duration_s, record=record)
    report = evaluate_policies(
        policies, tasks, config, clamp=JointSpeedClamp(), out_dir=out, on_trial=progress
    )
    return report.rows, report.csv_path, report.md_path, report.png_path


def run(args: argparse.Namespace) -> int:
    from spd_apps.cmd_deploy import make_policy
    from spd_apps.policy_node import load_local_policy

    policies: dict[str, object] = {}
    for item in args.policy:
        name, sep, ckpt = item.partition("=")
        if not sep or not name or not ckpt:
            raise ValueError(f"--policy expects NAME=CKPT, got {item!r}")
        policies[name] = load_local_policy(ckpt, device=args.device, norm_stats=args.norm_stats)
    if args.checkpoint is not None or args.checkpoint_opt is not None or args.server is not None:
        policies["policy"] = make_policy(args)
    if not policies:
        raise ValueError("give a checkpoint, --server, or one or more --policy NAME=CKPT")
    out = Path(args.out)
    tasks = args.task or ["jenga_tower_extract"]
    _, csv_path, md_path, png = evaluate(
        policies, tasks, args.trials, args.seed, args.duration_s, out, args.record, args.quiet
    )
    sys.stdout.write(md_path.read_text())
    print(f"spd eval: wrote {csv_path}, {md_path}, {png}")
    return 0
