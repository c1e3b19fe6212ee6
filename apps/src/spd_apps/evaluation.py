"""Sim evaluation: N closed-loop trials per task and policy, the stage table (CSV + markdown), the stage plot.

The plot is the paper's kind of figure: for each task, the fraction of trials whose rubric score reached
each stage (stage i reached = best score >= i during the trial), one bar per policy.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np

from spd_apps.closed_loop import RolloutResult


@dataclasses.dataclass
class EvalRow:
    policy: str
    task: str
    trials: int
    success_rate: float
    mean_score: float
    max_score: int
    stage_fractions: list[float]
    """stage_fractions[i] = fraction of trials that reached stage i + 1."""
    stage_names: list[str]


def summarize(policy: str, task: str, results: list[RolloutResult], stage_names: tuple[str, ...]) -> EvalRow:
    n = len(results)
    max_score = results[0].max_score
    best = np.array([r.stages_reached for r in results])
    return EvalRow(
        policy=policy,
        task=task,
        trials=n,
        success_rate=float(np.mean([r.success for r in results])),
        mean_score=float(best.mean()),
        max_score=max_score,
        stage_fractions=[float((best >= i).mean()) for i in range(1, max_score + 1)],
        stage_names=list(stage_names)[:max_score] or [f"stage {i}" for i in range(1, max_score + 1)],
    )


def write_table(rows: list[EvalRow], out_dir: Path) -> tuple[Path, Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out_dir / "eval.csv", out_dir / "eval.md"
    n_stages = max(len(r.stage_fractions) for r in rows)
    with csv_path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["policy", "task", "trials", "success_rate", "mean_score", "max_score"]
            + [f"stage_{i}" for i in range(1, n_stages + 1)]
        )
        for r in rows:
            w.writerow(
                [r.policy, r.task, r.trials, f"{r.success_rate:.3f}", f"{r.mean_score:.3f}", r.max_score]
                + [f"{x:.3f}" for x in r.stage_fractions]
            )
    lines = [
        "| policy | task | trials | success | mean score | "
        + " | ".join(f"stage {i}" for i in range(1, n_stages + 1))
        + " |",
        "|---|---|---|---|---|" + "---|" * n_stages,
    ]
    for r in rows:
        stages = [f"{x:.0%} ({name})" for x, name in zip(r.stage_fractions, r.stage_names)]
        stages += [""] * (n_stages - len(stages))
        lines.append(
            f"| {r.policy} | {r.task} | {r.trials} | {r.success_rate:.0%} | {r.mean_score:.2f} / {r.max_score} | "
            + " | ".join(stages)
            + " |"
        )
    md_path.write_text("\n".join(lines) + "\n")
    return csv_path, md_path


def plot_stages(rows: list[EvalRow], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(dict.fromkeys(r.task for r in rows))
    policies = list(dict.fromkeys(r.policy for r in rows))
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.5 * len(tasks), 3.4), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        task_rows = [r for r in rows if r.task == task]
        n_stages = max(len(r.stage_fractions) for r in task_rows)
        width = 0.8 / max(len(policies), 1)
        for j, pol in enumerate(policies):
            r = next((r for r in task_rows if r.policy == pol), None)
            if r is None:
                continue
            x = np.arange(len(r.stage_fractions)) + (j - (len(policies) - 1) / 2) * width
            ax.bar(x, r.stage_fractions, width, label=f"{pol} (n={r.trials})")
        names = task_rows[0].stage_names
        ax.set_xticks(np.arange(n_stages), names[:n_stages], rotation=20, fontsize=8)
        ax.set_ylim(0, 1.05)
        ax.set_ylabel("fraction of trials reaching stage")
        ax.set_title(task, fontsize=10)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
