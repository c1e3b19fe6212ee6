"""`spd demo`: the whole pipeline on a laptop CPU in one go, with progress, ending in a report.

    spd demo                      ~ a few minutes on 2 cores: writes runs/demo/report/ and prints where
    spd demo --quick              the reduced version the test runs (1 episode, 10 steps, 1 short trial)

Steps (each a library call, the same ones the single commands make):
  1. scripted collection (`spd script`): Jenga episodes through the retargeter, recorded by SimEpisodeWriter
  2. contact-span cutting and the 30 Hz training format (`spd data build`)
  3. rendering of the three cameras at 224x168 (`spd render`)
  4. a short training run of a small policy (`spd train --small`), with the training augmentations on
     (object tint, background swap, left/right mirror, counted in the run's augment.json); a PNG grid of
     samples before and after them (`spd data preview-augment`)
  5. closed-loop evaluation in sim, scored by the task rubric (`spd eval`)
  6. the report: loss curve (PNG), stage plot (PNG), augmentation preview (PNG), summary.txt
Reruns resume: finished episodes, dataset files and rendered frames are kept; training and the
evaluation start over.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

DEMO_TASK = "jenga_tower_extract"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="runs/demo", help="working folder (default runs/demo)")
    parser.add_argument("--task", default=DEMO_TASK, help=f"scripted task (default {DEMO_TASK})")
    parser.add_argument("--episodes", type=int, default=6, help="scripted attempts (default 6)")
    parser.add_argument("--steps", type=int, default=150, help="training steps (default 150)")
    parser.add_argument("--trials", type=int, default=3, help="closed-loop evaluation trials (default 3)")
    parser.add_argument("--trial-s", type=float, default=6.0, help="length of a trial [s] (default 6)")
    parser.add_argument("--seed", type=int, default=0, help="first collection seed (default 0)")
    parser.add_argument(
        "--quick", action="store_true", help="the reduced demo: 1 episode, 10 steps, 1 trial of 2 s"
    )
    parser.add_argument("--fresh", action="store_true", help="delete OUT first instead of resuming")


class Stage:
    """Numbered progress lines with wall times."""

    def __init__(self, n: int):
        self.n, self.k, self.t0 = n, 0, time.perf_counter()
        self.times: dict[str, float] = {}
        self._start = self.t0
        self._name = ""

    def begin(self, key: str, name: str) -> None:
        self._close()
        self.k += 1
        self._name = key
        self._start = time.perf_counter()
        print(f"[{self.k}/{self.n}] {name} ...", flush=True)

    def _close(self) -> None:
        if self._name:
            dt = time.perf_counter() - self._start
            self.times[self._name] = dt
            print(f"      done in {dt:.1f} s", flush=True)

    def end(self) -> float:
        self._close()
        self._name = ""
        return time.perf_counter() - self.t0


def run(args: argparse.Namespace) -> int:
    from spd_data import TrainingFormatConfig, build_training_dataset, render_dataset
    from spd_vr import run_scripted_episode

    if args.quick:
        args.episodes, args.steps, args.trials, args.trial_s = 1, 10, 1, 2.0
    out = Path(args.out)
    if args.fresh and out.exists():
        shutil.rmtree(out)
    episodes_dir, dataset, run_dir, report = out / "episodes", out / "dataset", out / "policy", out / "report"
    stage = Stage(6)

    stage.begin(
        "collect",
        f"scripted collection: {args.episodes} x {args.task} (wrist poses + keypoints -> Retargeter)",
    )
    results = []
    for i in range(args.episodes):
        seed = args.seed + i
        existing = episodes_dir / f"{args.task}_seed{seed:04d}.h5"
        r = (
            run_scripted_episode(args.task, seed, episodes_dir, keep_failed=False)
            if not existing.exists()
            else None
        )
        if r is not None:
            results.append(r)
            print(
                f"      seed {seed}: score {r.score}/{r.max_score} {'kept' if r.success else 'discarded'} ({r.wall_s:.1f} s)",
                flush=True,
            )
        else:
            print(f"      seed {seed}: kept from an earlier run", flush=True)
    kept = sorted(episodes_dir.glob("*.h5"))
    if not kept:
        # No successful attempt: keep the last one anyway so the rest of the pipeline has data to show.
        r = run_scripted_episode(args.task, args.seed + args.episodes, episodes_dir, keep_failed=True)
        results.append(r)
        kept = sorted(episodes_dir.glob("*.h5"))
        print(f"      no success yet: keeping a failed attempt (seed {r.seed}) to continue", flush=True)

    stage.begin("cut", "contact-span cutting and the 30 Hz training format")
    build = build_training_dataset(episodes_dir, dataset, TrainingFormatConfig(image_stride=8))
    print(
        f"      {len(build.written)} written, {len(build.kept)} kept, {build.cut_steps} contact-free steps cut",
        flush=True,
    )

    stage.begin("render", "rendering 3 cameras at 224x168 (CPU)")
    n = render_dataset(dataset, backend="cpu", progress=True)
    print(f"      {n} image steps rendered", flush=True)

    stage.begin("train", f"training the small policy for {args.steps} steps")
    if run_dir.exists():
        shutil.rmtree(run_dir)
    from spd_apps import cmd_train

    train_args = cmd_train.build_parser("spd train", "").parse_args(
        [
            "--dataset",
            str(dataset),
            "--small",
            "--steps",
            str(args.steps),
            "--run-dir",
            str(run_dir),
            "--log-every",
            str(max(1, args.steps // 15)),
            "--ckpt-every",
            str(10**9),
            "--quiet",
        ]
    )
    summary = cmd_train.run_training(train_args)
    print(f"      final loss {summary['final_loss']:.3f} at {summary['steps_per_s']:.2f} steps/s", flush=True)
    aug = summary.get("augment") or {}
    aug_line = (
        f"augmented samples: tint {aug['tint']}, background {aug['background']}, mirror {aug['mirror']} "
        f"of {aug['samples']} ({run_dir / 'augment.json'})"
        if aug.get("enabled")
        else f"augmentations off ({aug.get('note', 'no augment hook')})"
    )
    print(f"      {aug_line}", flush=True)
    from spd_data import preview_augmentations

    report.mkdir(parents=True, exist_ok=True)
    preview_png = preview_augmentations(dataset, report / "augment_preview.png", samples=3)

    stage.begin("eval", f"closed-loop evaluation: {args.trials} trial(s) of {args.trial_s:.0f} s in sim")
    from spd_apps.cmd_eval import evaluate
    from spd_policy import PolicyRuntime

    policy = PolicyRuntime.load(run_dir)
    rows, csv_path, md_path, stage_png = evaluate(
        {"demo-policy": policy},
        [args.task],
        args.trials,
        None,  # held-out seeds: spd_vr.EVAL_SEED_BASE
        args.trial_s,
        report,
        record=True,
        quiet=False,
    )

    stage.begin("report", "report")
    report.mkdir(parents=True, exist_ok=True)
    loss_png = report / "loss.png"
    plot_loss(run_dir / "loss.csv", loss_png)
    total_s = stage.end()
    scripted_rate = sum(r.success for r in results) / len(results) if results else float("nan")
    row = rows[0]
    lines = [
        "SPD demo report",
        f"task: {args.task}",
        f"scripted collection: {len(results)} new attempt(s), success rate {scripted_rate:.0%}; {len(kept)} episode(s) kept",
        f"training data: {len(build.written) + len(build.kept)} training episode(s), {build.cut_steps} contact-free steps cut; {n} image steps rendered",
        f"training: {summary['steps']} steps of the small policy, final loss {summary['final_loss']:.3f}",
        f"training {aug_line}",
        f"augmentation preview: {preview_png}",
        f"evaluation: {row.trials} trial(s), success rate {row.success_rate:.0%}, mean score {row.mean_score:.2f} / {row.max_score}; "
        + ", ".join(f"{name} {frac:.0%}" for name, frac in zip(row.stage_names, row.stage_fractions)),
        f"wall time: {total_s:.0f} s (" + ", ".join(f"{k} {v:.0f} s" for k, v in stage.times.items()) + ")",
        f"loss curve: {loss_png}",
        f"stage plot: {stage_png}",
        f"evaluation table: {md_path} ({csv_path.name})",
        f"rollouts: {report / 'rollouts'} (spd view episode PATH)",
    ]
    (report / "summary.txt").write_text("\n".join(lines) + "\n")
    (report / "summary.json").write_text(
        json.dumps(
            {
                "task": args.task,
                "scripted_success_rate": scripted_rate,
                "episodes_kept": len(kept),
                "train": summary,
                "eval": {
                    "trials": row.trials,
                    "success_rate": row.success_rate,
                    "mean_score": row.mean_score,
                    "stage_fractions": row.stage_fractions,
                },
                "wall_s": total_s,
                "stage_wall_s": stage.times,
            },
            indent=2,
        )
    )
    print("\n".join(lines))
    print(f"spd demo: report in {report}/ (summary.txt, loss.png, stages.png)")
    sys.stdout.flush()
    return 0


def plot_loss(loss_csv: Path, path: Path) -> Path:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps, losses = [], []
    with loss_csv.open() as f:
        for row in csv.DictReader(f):
            steps.append(int(row["step"]))
            losses.append(float(row["loss"]))
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(steps, losses, marker="o", ms=3)
    ax.set_xlabel("training step")
    ax.set_ylabel("flow-matching loss")
    ax.set_title("spd demo: training loss")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
