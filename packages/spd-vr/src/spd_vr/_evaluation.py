"""Sim evaluation: N closed-loop trials per task and policy, the stage table (CSV + markdown), the stage plot.

    report = evaluate_policies({"ft": policy_a, "scratch": policy_b}, ["jenga_tower_extract"], EvalConfig(trials=20),
                      clamp=JointSpeedClamp(), out_dir="runs/eval")
    report.rows[0].stage_fractions, report.md_path, report.png_path

Trial i of every policy uses seed `EvalConfig.seed + i` of the task registry, so all policies see the same
placements. The plot is the paper's kind of figure: for each task, the fraction of trials whose rubric score
reached each stage (stage i reached = best score >= i during the trial), one bar per policy. The plot needs
the `plot` extra (matplotlib); the table does not.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from spd_sim import ClosedLoopPolicy, CommandFilter
from spd_vr._policy_rollout import rollout
from spd_vr._trial import TrialResult


@dataclasses.dataclass
class EvalRow:
    policy: str
    task: str
    trials: int
    success_rate: float
    mean_score: float
    """Mean over trials of the best rubric score reached."""
    max_score: int
    stage_fractions: list[float]
    """stage_fractions[i] = fraction of trials that reached stage i + 1."""
    stage_names: list[str]


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    trials: int = 20
    """Trials per task and policy."""
    seed: int = 1000
    """Seed of trial 0 (1000: unseen by `spd script`'s defaults)."""
    duration_s: float = 8.0
    """Length of a trial [s]."""
    record: bool = False
    """Record every trial under `out_dir/rollouts/`."""

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise ValueError(f"EvalConfig.trials must be >= 1, got {self.trials}")
        if not self.duration_s > 0:
            raise ValueError(f"EvalConfig.duration_s must be positive [s], got {self.duration_s}")


@dataclasses.dataclass
class EvalReport:
    rows: list[EvalRow]
    trials: list[dict]
    """One dict per trial: `policy` plus the TrialResult's fields (also in trials.json)."""
    csv_path: Path
    md_path: Path
    png_path: Path


def eval_row(
    policy: str, task: str, results: list[TrialResult], stage_names: tuple[str, ...] | None = None
) -> EvalRow:
    """The table row of one policy on one task; stage names default to the trials' rubric stages. Success:
    the task's success stage reached at some tick (`TrialResult.reached_success`)."""
    if not results:
        raise ValueError(f"no trials to summarize for {policy!r} on {task!r}")
    n = len(results)
    max_score = results[0].max_score
    names = tuple(stage_names if stage_names is not None else results[0].stage_names)
    best = np.array([r.stages_reached for r in results])
    return EvalRow(
        policy=policy,
        task=task,
        trials=n,
        success_rate=float(np.mean([r.reached_success for r in results])),
        mean_score=float(best.mean()),
        max_score=max_score,
        stage_fractions=[float((best >= i).mean()) for i in range(1, max_score + 1)],
        stage_names=list(names)[:max_score] or [f"stage {i}" for i in range(1, max_score + 1)],
    )


def write_table(rows: list[EvalRow], out_dir: str | Path) -> tuple[Path, Path]:
    """`eval.csv` and `eval.md` in `out_dir`: one row per policy and task."""
    out_dir = Path(out_dir)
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


def plot_stages(rows: list[EvalRow], path: str | Path) -> Path:
    """The stage plot (PNG): per task, the fraction of trials reaching each stage, one bar per policy."""
    from spd_vr._plot import pyplot

    plt = pyplot()
    path = Path(path)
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


def evaluate_policies(
    policies: dict[str, ClosedLoopPolicy],
    tasks: list[str],
    config: EvalConfig,
    *,
    clamp: CommandFilter,
    out_dir: str | Path,
    on_trial: Callable[[int, int, str, TrialResult], None] | None = None,
) -> EvalReport:
    """`config.trials` rollouts per policy and task; writes eval.csv, eval.md, stages.png, trials.json (and
    the rollouts with `config.record`) to `out_dir`. `on_trial(done, total, policy_name, result)` after
    each trial."""
    if not policies:
        raise ValueError("evaluate_policies needs at least one policy (name -> policy)")
    if not tasks:
        raise ValueError("evaluate_policies needs at least one task")
    out = Path(out_dir)
    rows, raw = [], []
    total = len(policies) * len(tasks) * config.trials
    done = 0
    for name, policy in policies.items():
        for task in tasks:
            results = []
            for i in range(config.trials):
                seed = config.seed + i
                rec = out / "rollouts" / f"{name}_{task}_seed{seed:04d}.h5" if config.record else None
                r = rollout(policy, task, seed, clamp=clamp, duration_s=config.duration_s, record_path=rec)
                results.append(r)
                raw.append({"policy": name, **dataclasses.asdict(r)})
                done += 1
                if on_trial is not None:
                    on_trial(done, total, name, r)
            rows.append(eval_row(name, task, results))
    csv_path, md_path = write_table(rows, out)
    png = plot_stages(rows, out / "stages.png")
    (out / "trials.json").write_text(json.dumps(raw, indent=2))
    return EvalReport(rows, raw, csv_path, md_path, png)
