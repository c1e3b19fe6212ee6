"""`spd eval`: the paper's evaluation protocol: N closed-loop sim trials per task and policy from held-out
randomized placements, each as long as the task's registered duration, scored by the task rubric.

    spd eval runs/demo/policy --task bottles_toss_in_bin --trials 20 --out runs/eval
    spd eval --policy trained=runs/a --policy untrained=runs/b --task jenga_tower_extract --out runs/eval
    spd eval runs/demo/policy --baseline --task cups_pyramid     # + the hold-still baseline on the same seeds

Writes `eval.csv` and `eval.md` (one row per policy and task: success rate with its standard error and
Wilson 95 % interval, normalized progress = best score / max score with its standard error and 95 %
interval, the rate of trials reaching each stage with Wilson intervals), `stages.png` (success and
progress with 95 % error bars, and the stage rates) and `trials.json`. Trial i uses seed `--seed + i` of
the task registry, the same for every policy; the default first seed (spd-vr's `EVAL_SEED_BASE`, 2**31)
is above every seed collection uses. A trial lasts the task's `target_duration_s` (e.g. 60 s for
bottles) unless `--duration-s` sets one length for every task.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from spd_apps.cmd_deploy import add_policy_arguments
from spd_apps.scene_actuation import add_actuation_argument, with_actuation
from spd_apps.scene_domain import add_domain_argument, scene_config_for

BASELINE_NAME = "hold"
"""The row name of `--baseline` (spd-sim's `HoldPolicy`); not a name `--policy` may take."""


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
        "--baseline",
        action="store_true",
        help=f"also score the hold-still baseline (spd_sim.HoldPolicy) as {BASELINE_NAME!r} on the same seeds: "
        "the progress a task gives for doing nothing",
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
        default=None,
        help="seed of trial 0 (default 2**31: held out, above every seed collection uses)",
    )
    parser.add_argument(
        "--duration-s",
        type=float,
        default=None,
        help="one trial length [s] for every task (default: each task's registered duration, e.g. 60 for bottles)",
    )
    parser.add_argument("--out", default="runs/eval", help="folder for eval.csv, eval.md, stages.png")
    parser.add_argument("--record", action="store_true", help="record every trial under OUT/rollouts/")
    parser.add_argument("--quiet", action="store_true", help="only the table")
    add_domain_argument(parser)
    add_actuation_argument(parser)


def evaluate(
    policies: dict[str, object],
    tasks: list[str],
    trials: int,
    seed: int | None,
    duration_s: float | None,
    out: Path,
    record: bool,
    quiet: bool,
    domain: str = "source",
    actuation: str = "servo",
):
    """spd-vr's `evaluate_policies` with the default joint-speed clamp, printing a line per trial unless `quiet`.
    `seed` None: the held-out default; `duration_s` None: each task's registered duration; `domain` "source"
    or "target" (`spd_apps.scene_domain`); `actuation` "servo" or "follower" (`spd_apps.scene_actuation`)."""
    from spd_hw import JointSpeedClamp
    from spd_vr import EVAL_SEED_BASE, EvalConfig, evaluate_policies

    def progress(done: int, total: int, name: str, r) -> None:
        if not quiet:
            print(
                f"[{done}/{total}] {name} {r.task} seed {r.seed}: best {r.stages_reached}/{r.max_score} ({r.wall_s:.1f} s)",
                flush=True,
            )

    config = EvalConfig(
        trials=trials,
        seed=EVAL_SEED_BASE if seed is None else seed,
        duration_s=duration_s,
        record=record,
        scene_config=with_actuation(scene_config_for(domain), actuation),
    )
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
        if name == BASELINE_NAME:
            raise ValueError(f"--policy name {BASELINE_NAME!r} is the --baseline row's; choose another name")
        if name in policies:
            raise ValueError(f"--policy name {name!r} is given twice")
        policies[name] = load_local_policy(ckpt, device=args.device, norm_stats=args.norm_stats)
    if args.checkpoint is not None or args.checkpoint_opt is not None or args.server is not None:
        policies["policy"] = make_policy(args)
    if args.baseline:
        from spd_sim import HoldPolicy

        policies[BASELINE_NAME] = HoldPolicy()
    if not policies:
        raise ValueError("give a checkpoint, --server, one or more --policy NAME=CKPT, or --baseline")
    out = Path(args.out)
    tasks = args.task or ["jenga_tower_extract"]
    _, csv_path, md_path, png = evaluate(
        policies,
        tasks,
        args.trials,
        args.seed,
        args.duration_s,
        out,
        args.record,
        args.quiet,
        args.domain,
        args.actuation,
    )
    sys.stdout.write(md_path.read_text())
    print(f"spd eval: wrote {csv_path}, {md_path}, {png}")
    return 0
