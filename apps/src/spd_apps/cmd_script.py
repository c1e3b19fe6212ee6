"""`spd script`: record demonstrations with the scripted operator, through the same path as a human in VR.

    spd script --task jenga_tower_extract --episodes 10 --out runs/scripted
    spd script --task all --episodes 20 --out runs/scripted --no-record    success rates only
    spd script --task mugs_hang_mug --domain target --no-record            in the target domain
    spd script --task mugs_hang_mug --actuation follower --no-record        arms on the real control path

Wrist poses and 25 hand keypoints per hand go through spd-retarget's Retargeter; episodes are written by
spd-data's SimEpisodeWriter exactly as spd-vr writes a human's; each is scored by the task's rubric.
Prints one line per episode and a table of success rates per task; `--json` writes them as JSON too.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from spd_apps.scene_actuation import add_actuation_argument, with_actuation
from spd_apps.scene_domain import add_domain_argument, scene_config_for


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--task",
        action="append",
        default=None,
        help="task to perform (repeatable; 'all': every scripted task)",
    )
    parser.add_argument("--episodes", type=int, default=5, help="episodes per task (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="first seed; episode i uses seed + i (default 0)")
    parser.add_argument("--out", default="runs/scripted", help="episode folder (default runs/scripted)")
    parser.add_argument("--no-record", action="store_true", help="score only, write no episodes")
    parser.add_argument(
        "--keep-failures", action="store_true", help="keep episodes that did not succeed (default: removed)"
    )
    parser.add_argument("--json", default=None, metavar="PATH", help="also write per-episode results here")
    parser.add_argument("--quiet", action="store_true", help="only the summary table")
    add_domain_argument(parser)
    add_actuation_argument(parser)


def format_summary(summary: dict) -> str:
    lines = ["| task | episodes | success rate | mean score / max |", "|---|---|---|---|"]
    for task, s in summary.items():
        lines.append(
            f"| {task} | {s['episodes']} | {s['success_rate']:.0%} | {s['mean_score']:.2f} / {s['max_score']} |"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from spd_vr import UnknownScriptedTask, run_scripted_episode, scripted_tasks, summarize_trials

    tasks = args.task or ["all"]
    if "all" in tasks:
        tasks = scripted_tasks()
    for t in tasks:  # every task checked before the first episode runs
        if t not in scripted_tasks():
            raise UnknownScriptedTask(t, scripted_tasks())
    results = []
    out = None if args.no_record else Path(args.out)
    total = len(tasks) * args.episodes
    scene_config = with_actuation(scene_config_for(args.domain), args.actuation)
    for task in tasks:
        for i in range(args.episodes):
            r = run_scripted_episode(
                task, args.seed + i, out, keep_failed=args.keep_failures, scene_config=scene_config
            )
            results.append(r)
            if not args.quiet:
                print(
                    f"[{len(results)}/{total}] {task} seed {r.seed}: score {r.score}/{r.max_score} "
                    f"{'success' if r.success else 'fail'} ({r.n_ticks} ticks, {r.wall_s:.1f} s)"
                    + (f" -> {r.path}" if r.path else ""),
                    flush=True,
                )
    summary = summarize_trials(results)
    print(format_summary(summary))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(
            json.dumps({"summary": summary, "episodes": [dataclasses.asdict(r) for r in results]}, indent=2)
        )
    sys.stdout.flush()
    return 0
