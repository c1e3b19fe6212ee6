"""`spd data build|stats|export|edit|preview-augment`: datasets (spd-data).

spd data build episodes/ runs/dataset          validate, resample to 30 Hz, cut contact-free spans
spd data stats runs/dataset                    episodes and minutes per scene and task
spd data export runs/dataset OUT               LeRobot v3.0 (spd-data's exporter; `spd data export --help`)
spd data edit runs/dataset ...                 delete / split / merge (spd-data's editor)
spd data preview-augment runs/dataset          PNG grid: samples before / after the training augmentations
"""

from __future__ import annotations

import argparse

ACTIONS = ("build", "stats", "export", "edit", "preview-augment")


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


def preview_augment(argv: list[str]) -> int:
    from spd_data import preview_augmentations

    p = argparse.ArgumentParser(
        prog="spd data preview-augment",
        description="write a PNG grid of training samples as the policy sees them: original, tint, "
        "background, mirror (each alone) and one draw of the training mix",
    )
    p.add_argument("dataset", help="rendered training dataset folder")
    p.add_argument("--out", default=None, help="PNG to write (default DATASET/augment_preview.png)")
    p.add_argument("--samples", type=int, default=4, help="rows: windows drawn by the loader (default 4)")
    p.add_argument("--seed", type=int, default=0, help="sampler and augmentation seed (default 0)")
    for name in ("tint", "background", "mirror"):
        p.add_argument(f"--p-{name}", type=float, default=0.5, help=f"training-mix probability of {name}")
    a = p.parse_args(argv)
    out = a.out or f"{a.dataset.rstrip('/')}/augment_preview.png"
    probs = {"tint": a.p_tint, "background": a.p_background, "mirror": a.p_mirror}
    path = preview_augmentations(a.dataset, out, samples=a.samples, seed=a.seed, probabilities=probs)
    print(f"spd data preview-augment: {path}")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.action == "build":
        return build(args.argv)
    if args.action == "preview-augment":
        return preview_augment(args.argv)
    if args.action == "stats":
        from spd_data import stats_command

        return stats_command(args.argv)
    if args.action == "export":
        from spd_data import export_command

        return int(export_command(args.argv) or 0)
    from spd_data import edit_command

    return int(edit_command(args.argv) or 0)
