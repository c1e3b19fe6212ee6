"""`spd data build|stats|export|edit`: datasets (spd-data).

spd data build episodes/ runs/dataset          validate, resample to 30 Hz, cut contact-free spans
spd data stats runs/dataset                    episodes and minutes per scene and task
spd data export runs/dataset --format lerobot  (spd-data's exporter; flags: `spd data export --help`)
spd data edit runs/dataset ...                 delete / split / merge (spd-data's editor)
"""

from __future__ import annotations

import argparse

from spd_apps.library_entry import entry_point

ACTIONS = ("build", "stats", "export", "edit")
EXPORT = [("spd_data._lerobot_export", "main"), ("spd_data.export", "main")]
EDIT = [("spd_data._edit", "main"), ("spd_data.dataset_edit", "main")]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("action", choices=ACTIONS, help="what to do")
    parser.add_argument("argv", nargs=argparse.REMAINDER, help="arguments of the action (see above)")


def build(argv: list[str]) -> int:
    from spd_data import ContactCutConfig, TrainingFormatConfig, build_training_dataset

    p = argparse.ArgumentParser(prog="spd data build", description="validate, resample, contact-cut, write")
    p.add_argument("episodes", help="folder of recorded episodes (sim or real), searched recursively")
    p.add_argument("out", help="training dataset folder to write (resumes a stopped build)")
    p.add_argument("--image-stride", type=int, default=8, help="store images every N grid steps (default 8)")
    p.add_argument(
        "--max-no-contact-s", type=float, default=10.0, help="cut contact-free runs longer than this [s]"
    )
    p.add_argument("--quiet", action="store_true", help="no progress")
    a = p.parse_args(argv)
    config = TrainingFormatConfig(
        image_stride=a.image_stride, cuts=ContactCutConfig(max_no_contact_s=a.max_no_contact_s)
    )
    report = build_training_dataset(a.episodes, a.out, config, progress=not a.quiet)
    print(
        f"spd data build: {len(report.written)} written, {len(report.kept)} kept, "
        f"{len(report.invalid)} invalid, {report.cut_steps} contact-free steps cut -> {a.out}"
    )
    for bad in report.invalid:
        print(f"  invalid: {bad}")
    return 0 if not report.invalid else 1


def run(args: argparse.Namespace) -> int:
    if args.action == "build":
        return build(args.argv)
    if args.action == "stats":
        from spd_data import stats_command

        return stats_command(args.argv)
    candidates, purpose = {
        "export": (EXPORT, "dataset export (LeRobot format)"),
        "edit": (EDIT, "dataset editing (delete / split / merge)"),
    }[args.action]
    return int(entry_point("spd-data", candidates, purpose)(args.argv) or 0)
