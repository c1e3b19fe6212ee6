"""Sim evaluation, the paper's protocol: N closed-loop trials per task and policy on held-out seeds, each
as long as the task's registered duration; rates and progress with standard errors and 95 % intervals.

    report = evaluate_policies({"ft": policy_a, "scratch": policy_b}, ["bottles_toss_in_bin"], EvalConfig(trials=20),
                      clamp=JointSpeedClamp(), out_dir="runs/eval")
    report.rows[0].success, report.rows[0].progress, report.md_path, report.png_path

Trials: trial i of every policy uses seed `EvalConfig.seed + i` of the task registry, so all policies see
the same placements; the default first seed `EVAL_SEED_BASE` (2**31) lies above every seed that collection
uses (VR collection draws episode seeds below 2**31, `spd script` counts up from 0), so evaluation
placements are held out; a row says `held_out=False` when its seeds are not. A trial lasts the task's
`target_duration_s` from spd-sim's registry (the paper's per-task timeouts, e.g. 60 s for bottles) unless
`EvalConfig.duration_s` overrides it for every task.

Per policy and task (`EvalRow`): success rate (the task's success stage reached at some tick) with its
standard error and Wilson 95 % interval; normalized progress, the mean over trials of best score /
max score, with its standard error and normal 95 % interval; the rate of reaching each rubric stage
(stage i reached = best score >= i) with Wilson intervals (`spd_vr._eval_statistics`). Files: `eval.csv`,
`eval.md`, `stages.png` (success and progress with 95 % error bars, and the stage rates, one bar per policy),
`trials.json`. The plot needs the `plot` extra (matplotlib); the tables do not.

Parallel: `evaluate_policies(..., workers=16)` spreads the trials over 16 spawned processes; give each
policy as a factory there (`{"ft": functools.partial(PolicyRuntime.load, "runs/ft")}`), built once per
worker. A policy with `new_session(seed=...)` (spd-policy's runtime) runs every trial in a fresh session
seeded with the trial's seed, serial or not, so the rows and trials.json equal the serial run's (tested).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from spd_sim import ClosedLoopPolicy, CommandFilter, SceneConfig
from spd_sim import tasks as task_registry
from spd_vr._errors import InvalidConfigError
from spd_vr._eval_statistics import Estimate, mean_estimate, rate_estimate
from spd_vr._policy_rollout import rollout
from spd_vr._trial import TrialResult

EVAL_SEED_BASE = 2**31
"""First evaluation seed: collection never uses seeds at or above it (see the module docstring)."""


@dataclasses.dataclass
class EvalRow:
    """One policy on one task: `trials` trials on seeds `seeds`, each `duration_s` [s] long."""

    policy: str
    task: str
    trials: int
    seeds: list[int]
    duration_s: float
    held_out: bool
    """True when every seed is >= `EVAL_SEED_BASE` (never used by collection)."""
    successes: int
    success: Estimate
    """Success rate: value, standard error sqrt(p (1 - p) / n), Wilson 95 % interval."""
    progress: Estimate
    """Normalized progress (best score / max score, mean over trials): value, SE, normal 95 % interval."""
    mean_score: float
    """Mean over trials of the best rubric score reached (not normalized)."""
    max_score: int
    stage_rates: list[Estimate]
    """stage_rates[i]: rate of trials that reached stage i + 1, with its Wilson interval."""
    stage_names: list[str]

    @property
    def success_rate(self) -> float:
        return self.success.value

    @property
    def stage_fractions(self) -> list[float]:
        return [e.value for e in self.stage_rates]


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    trials: int = 20
    """Trials per task and policy."""
    seed: int = EVAL_SEED_BASE
    """Seed of trial 0 (default: held out from collection, `EVAL_SEED_BASE`)."""
    duration_s: float | None = None
    """Length of every trial [s]; None (default): each task's `target_duration_s` from the task registry."""
    record: bool = False
    """Record every trial under `out_dir/rollouts/`."""
    scene_config: SceneConfig = SceneConfig()
    """How every trial's scene is built; `SceneConfig(domain=TargetDomain())` evaluates in the target domain."""

    def __post_init__(self) -> None:
        if self.trials < 1:
            raise InvalidConfigError(f"EvalConfig.trials must be >= 1, got {self.trials}")
        if self.seed < 0:
            raise InvalidConfigError(f"EvalConfig.seed must be >= 0, got {self.seed}")
        if self.duration_s is not None and not self.duration_s > 0:
            raise InvalidConfigError(
                f"EvalConfig.duration_s must be positive [s] or None (the task's duration), got {self.duration_s}"
            )

    def seeds(self) -> list[int]:
        """The trial seeds, the same for every policy and task."""
        return [self.seed + i for i in range(self.trials)]

    def trial_duration_s(self, task: str) -> float:
        """How long a trial of `task` runs [s]: the override, else the task's registered duration."""
        if self.duration_s is not None:
            return float(self.duration_s)
        return float(task_registry.get(task).target_duration_s)


@dataclasses.dataclass
class EvalReport:
    rows: list[EvalRow]
    trials: list[dict]
    """One dict per trial: `policy` plus the TrialResult's fields (also in trials.json)."""
    csv_path: Path
    md_path: Path
    png_path: Path | None
    """stages.png, or None when matplotlib (spd-vr[plot]) is not installed."""


def eval_row(
    policy: str,
    task: str,
    results: list[TrialResult],
    stage_names: tuple[str, ...] | None = None,
    duration_s: float = math.nan,
) -> EvalRow:
    """The table row of one policy on one task; stage names default to the trials' rubric stages. Success:
    the task's success stage reached at some tick (`TrialResult.reached_success`); progress: best score /
    max score."""
    if not results:
        raise InvalidConfigError(f"no trials to summarize for {policy!r} on {task!r}")
    n = len(results)
    max_score = results[0].max_score
    if any(r.max_score != max_score for r in results) or max_score < 1:
        raise InvalidConfigError(f"trials of {task!r} disagree on max_score or have none: {max_score}")
    names = tuple(stage_names if stage_names is not None else results[0].stage_names)
    best = np.array([r.stages_reached for r in results])
    k = int(sum(bool(r.reached_success) for r in results))
    seeds = [int(r.seed) for r in results]
    return EvalRow(
        policy=policy,
        task=task,
        trials=n,
        seeds=seeds,
        duration_s=float(duration_s),
        held_out=all(s >= EVAL_SEED_BASE for s in seeds),
        successes=k,
        success=rate_estimate(k, n),
        progress=mean_estimate(best / max_score),
        mean_score=float(best.mean()),
        max_score=max_score,
        stage_rates=[rate_estimate(int((best >= i).sum()), n) for i in range(1, max_score + 1)],
        stage_names=list(names)[:max_score] or [f"stage {i}" for i in range(1, max_score + 1)],
    )


def _f(x: float) -> str:
    return "nan" if math.isnan(x) else f"{x:.4f}"


def _pct(e: Estimate) -> str:
    """`45% ± 11 [26, 66]` (value, SE, 95 % interval, in percent)."""
    if math.isnan(e.se):
        return f"{e.value:.0%} (n=1)"
    return f"{e.value:.0%} ± {100 * e.se:.0f} [{100 * e.low:.0f}, {100 * e.high:.0f}]"


def write_table(rows: list[EvalRow], out_dir: str | Path) -> tuple[Path, Path]:
    """`eval.csv` and `eval.md` in `out_dir`: one row per policy and task."""
    if not rows:
        raise InvalidConfigError("no rows to write")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out_dir / "eval.csv", out_dir / "eval.md"
    n_stages = max(len(r.stage_rates) for r in rows)
    with csv_path.open("w", newline="") as f:
        w = csv.writer(f)
        header = ["policy", "task", "trials", "seed_first", "seed_last", "held_out", "duration_s"]
        header += ["successes", "success_rate", "success_se", "success_ci95_low", "success_ci95_high"]
        header += ["progress", "progress_se", "progress_ci95_low", "progress_ci95_high"]
        header += ["mean_score", "max_score"]
        for i in range(1, n_stages + 1):
            header += [f"stage_{i}_rate", f"stage_{i}_ci95_low", f"stage_{i}_ci95_high"]
        w.writerow(header)
        for r in rows:
            line = [r.policy, r.task, r.trials, r.seeds[0], r.seeds[-1], int(r.held_out), f"{r.duration_s:g}"]
            line += [r.successes] + [_f(x) for x in dataclasses.astuple(r.success)]
            line += [_f(x) for x in dataclasses.astuple(r.progress)]
            line += [_f(r.mean_score), r.max_score]
            for e in r.stage_rates:
                line += [_f(e.value), _f(e.low), _f(e.high)]
            line += [""] * (len(header) - len(line))
            w.writerow(line)
    lines = [
        "Success: success stage reached (rate ± SE, Wilson 95% interval, in %). Progress: best score / max "
        "score (mean ± SE, normal 95% interval, in %). Stage i: trials whose best score reached i.",
        "",
        "| policy | task | trials (seeds) | s / trial | success | progress | mean score | "
        + " | ".join(f"stage {i}" for i in range(1, n_stages + 1))
        + " |",
        "|---|---|---|---|---|---|---|" + "---|" * n_stages,
    ]
    for r in rows:
        stages = [f"{e.value:.0%} ({name})" for e, name in zip(r.stage_rates, r.stage_names, strict=True)]
        stages += [""] * (n_stages - len(stages))
        seeds = f"{r.trials} ({r.seeds[0]}..{r.seeds[-1]}{'' if r.held_out else ', NOT held out'})"
        lines.append(
            f"| {r.policy} | {r.task} | {seeds} | {r.duration_s:g} | {_pct(r.success)} | {_pct(r.progress)} | "
            f"{r.mean_score:.2f} / {r.max_score} | " + " | ".join(stages) + " |"
        )
    md_path.write_text("\n".join(lines) + "\n")
    return csv_path, md_path


def _yerr(estimates: list[Estimate]) -> np.ndarray:
    """(2, n) distances from each value to its interval ends (0 where undefined) for matplotlib."""
    lo = [0.0 if math.isnan(e.low) else e.value - e.low for e in estimates]
    hi = [0.0 if math.isnan(e.high) else e.high - e.value for e in estimates]
    return np.array([lo, hi])


def plot_eval(rows: list[EvalRow], path: str | Path) -> Path:
    """The evaluation figure (PNG), one column per task: top, success rate and normalized progress per
    policy with 95 % error bars (Wilson / normal); bottom, the rate of trials reaching each stage (Wilson)."""
    from spd_vr._plot import pyplot

    plt = pyplot()
    path = Path(path)
    tasks = list(dict.fromkeys(r.task for r in rows))
    policies = list(dict.fromkeys(r.policy for r in rows))
    fig, axes = plt.subplots(2, len(tasks), figsize=(4.8 * len(tasks), 6.4), squeeze=False)
    width = 0.8 / max(len(policies), 1)
    for col, task in enumerate(tasks):
        task_rows = {r.policy: r for r in rows if r.task == task}
        top, bottom = axes[0][col], axes[1][col]
        for j, pol in enumerate(policies):
            r = task_rows.get(pol)
            if r is None:
                continue
            offset = (j - (len(policies) - 1) / 2) * width
            summary = [r.success, r.progress]
            top.bar(
                np.arange(2) + offset,
                [e.value for e in summary],
                width,
                yerr=_yerr(summary),
                capsize=3,
                label=f"{pol} (n={r.trials})",
            )
            x = np.arange(len(r.stage_rates)) + offset
            bottom.bar(x, r.stage_fractions, width, yerr=_yerr(r.stage_rates), capsize=2, label=pol)
        top.set_xticks([0, 1], ["success rate", "normalized progress"], fontsize=8)
        top.set_ylim(0, 1.05)
        top.set_title(f"{task} ({next(iter(task_rows.values())).duration_s:g} s trials)", fontsize=10)
        top.legend(fontsize=7)
        names = next(iter(task_rows.values())).stage_names
        bottom.set_xticks(np.arange(len(names)), names, rotation=20, fontsize=7)
        bottom.set_ylim(0, 1.05)
        bottom.set_ylabel("trials reaching stage (95% CI)", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


PolicySource = ClosedLoopPolicy | Callable[[], ClosedLoopPolicy]
"""A policy, or a zero-argument callable that builds one (e.g. `functools.partial(PolicyRuntime.load, run)`):
what `evaluate_policies` takes per name. A value with a `step` method is the policy itself."""


def _built(policy: PolicySource) -> ClosedLoopPolicy:
    return policy() if callable(policy) and not hasattr(policy, "step") else policy


def _trial_session(policy: ClosedLoopPolicy, seed: int) -> ClosedLoopPolicy:
    """The policy trial `seed` runs: a fresh session seeded with the trial's seed when the policy has
    `new_session(seed=...)` (spd-policy's `PolicyRuntime`: its own KV cache and noise generator), so a
    trial's outcome depends on its seed alone, not on the trials run before it (the parallel evaluation
    equals the serial one); else the policy itself, reset by the closed loop."""
    new_session = getattr(policy, "new_session", None)
    return new_session(seed=seed) if callable(new_session) else policy


def _one_trial(
    policy: ClosedLoopPolicy,
    task: str,
    seed: int,
    duration_s: float,
    record_path: Path | None,
    clamp: CommandFilter,
    scene_config: SceneConfig,
) -> TrialResult:
    return rollout(
        _trial_session(policy, seed),
        task,
        seed,
        clamp=clamp,
        duration_s=duration_s,
        record_path=record_path,
        scene_config=scene_config,
    )


_WORKER: dict = {}
"""A worker process's policies (built on first use), clamp and scene config (`_start_worker`)."""


def _start_worker(policies: dict, clamp: CommandFilter, scene_config: SceneConfig, threads: int) -> None:
    import os

    # before a policy factory imports torch: the cores are shared by the workers
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    _WORKER.update(sources=policies, built={}, clamp=clamp, scene_config=scene_config)


def _worker_trial(
    name: str, task: str, seed: int, duration_s: float, record_path: Path | None
) -> TrialResult:
    built = _WORKER["built"]
    if name not in built:
        built[name] = _built(_WORKER["sources"][name])
    return _one_trial(
        built[name], task, seed, duration_s, record_path, _WORKER["clamp"], _WORKER["scene_config"]
    )


def _cpu_count() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def evaluate_policies(
    policies: dict[str, PolicySource],
    tasks: list[str],
    config: EvalConfig,
    *,
    clamp: CommandFilter,
    out_dir: str | Path,
    on_trial: Callable[[int, int, str, TrialResult], None] | None = None,
    workers: int = 1,
) -> EvalReport:
    """`config.trials` rollouts per policy and task; writes eval.csv, eval.md, stages.png, trials.json (and
    the rollouts with `config.record`) to `out_dir`. `on_trial(done, total, policy_name, result)` after
    each trial. Unknown task names raise spd-sim's `UnknownNameError` (listing the tasks) before any trial.

    `policies` maps a name to a policy or to a zero-argument callable building one (`PolicySource`).
    `workers` > 1 runs the trials in that many spawned processes (each builds every policy it needs once;
    policies, factories, `clamp` and `config.scene_config` must pickle: give factories for models); the
    rows, trials.json and its order are those of the serial run (each trial depends on its seed alone,
    `_trial_session`), `on_trial` is called here in the parent as trials finish (`done` counts them)."""
    if not policies:
        raise InvalidConfigError("evaluate_policies needs at least one policy (name -> policy)")
    if not tasks:
        raise InvalidConfigError("evaluate_policies needs at least one task")
    if not (isinstance(workers, int) and workers >= 1):
        raise InvalidConfigError(
            f"workers must be a positive number of processes (1: this one), got {workers!r}"
        )
    durations = {task: config.trial_duration_s(task) for task in tasks}
    out = Path(out_dir)
    jobs = []  # (policy name, task, seed, record path) in the serial order
    for name in policies:
        for task in tasks:
            for seed in config.seeds():
                rec = out / "rollouts" / f"{name}_{task}_seed{seed:04d}.h5" if config.record else None
                jobs.append((name, task, seed, rec))
    total = len(jobs)
    results: dict[int, TrialResult] = {}
    if workers == 1:
        built: dict[str, ClosedLoopPolicy] = {}
        for j, (name, task, seed, rec) in enumerate(jobs):
            if name not in built:
                built[name] = _built(policies[name])
            r = _one_trial(built[name], task, seed, durations[task], rec, clamp, config.scene_config)
            results[j] = r
            if on_trial is not None:
                on_trial(j + 1, total, name, r)
    else:
        results = _trials_in_processes(
            jobs, durations, policies, clamp, config.scene_config, workers, on_trial
        )
    rows, raw = [], []
    for name in policies:
        for task in tasks:
            trial_results = [results[j] for j, job in enumerate(jobs) if job[:2] == (name, task)]
            raw += [{"policy": name, **dataclasses.asdict(r)} for r in trial_results]
            rows.append(eval_row(name, task, trial_results, duration_s=durations[task]))
    csv_path, md_path = write_table(rows, out)
    try:
        png = plot_eval(rows, out / "stages.png")
    except ImportError as e:  # the tables need no matplotlib; only the figure needs spd-vr[plot]
        warnings.warn(f"{e}; wrote the tables without stages.png", stacklevel=2)
        png = None
    (out / "trials.json").write_text(json.dumps(raw, indent=2))
    return EvalReport(rows, raw, csv_path, md_path, png)


def _trials_in_processes(
    jobs: list[tuple[str, str, int, Path | None]],
    durations: dict[str, float],
    policies: dict[str, PolicySource],
    clamp: CommandFilter,
    scene_config: SceneConfig,
    workers: int,
    on_trial: Callable[[int, int, str, TrialResult], None] | None,
) -> dict[int, TrialResult]:
    """The trials `jobs` in `workers` spawned processes; job index -> result."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    n = min(workers, len(jobs))
    results: dict[int, TrialResult] = {}
    with ProcessPoolExecutor(
        n,
        mp_context=mp.get_context("spawn"),
        initializer=_start_worker,
        initargs=(dict(policies), clamp, scene_config, max(1, _cpu_count() // n)),
    ) as pool:
        futures = {
            pool.submit(_worker_trial, name, task, seed, durations[task], rec): j
            for j, (name, task, seed, rec) in enumerate(jobs)
        }
        try:
            for future in as_completed(futures):
                j = futures[future]
                results[j] = future.result()
                if on_trial is not None:
                    on_trial(len(results), len(jobs), jobs[j][0], results[j])
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    return results
