"""`spd experiment`: the whole study of issue 19 from scratch, resumable, with progress, ending in results.md.

    spd experiment run --scale smoke --out runs/smoke --task mugs_hang_mug --eval-task mugs_hang_mug
    spd experiment run --scale cpu --out runs/study            about an hour of a 2-core box per pass
    spd experiment run --scale paper --out runs/paper          50 trials per policy and task, published sizes
    spd experiment report --out runs/study [--results docs/results.md]   results.md again from the run
    spd experiment plan --scale cpu                            the stages a run would make, nothing run
    spd experiment run --scale device --workers auto --until data --out runs/gpu   a part, then resume
    spd experiment run --scale device --set eval_trials=30 ...  a scale resized (any StudyScale field)

Stages (each a library call, the same ones `spd script`, `spd data build`, `spd render`, `spd train`,
`spd finetune` and `spd eval` make):
  1. pre-training set: the scripted operator on every task `spd_vr.scripted_tasks()` lists, source domain,
     N kept episodes per task (seeds 0, 1, ...)
  2. target sets: each evaluation task with a script, in the target domain, M kept episodes (seeds from
     1,000,000: disjoint from pre-training); evaluation tasks without a script are skipped, said so
  3. data: contact cuts + 30 Hz training format, then the three cameras rendered, per set
  4. one multi-task policy pre-trained on the pre-training set
  5. per evaluation task: fine-tuned from it, and trained from scratch on the same target set, same steps
  6. closed-loop evaluation in the target domain (spd-vr's `evaluate_policies`: per-task timeouts, rubric
     progress, per-stage rates, intervals; the same held-out seeds for every policy)
  7. the w/c ablation (w in {1, 32}, c in {8, 32}) in both regimes on the first two evaluation tasks
  8. OUT/results.md: tables, loss curves pre-trained vs scratch (PNG per task), command lines, sizes, costs
Every stage writes under OUT and leaves OUT/stages/<stage>.json with its configuration hash; a rerun skips
the stages finished with the same configuration and resumes the interrupted one (`spd_apps.stage_markers`).
Scales: `spd_apps.study_plan.SCALES`.

`--workers N` (default 1: one stage and one trial at a time, in this process; `auto` or 0: every core of
the affinity mask) runs the work side by side in N spawned processes: the scripted attempts of every set
at once, kept as the serial run keeps them (`spd_apps.study_collection`), each set rendered by N processes
(spd-data's `render_dataset(processes=)`), every variant's pre-training, then every fine-tune and
from-scratch training (`spd_apps.process_pool`; on CUDA they share the GPU), and each evaluation's trials (spd-vr's
`evaluate_policies(workers=)`: the serial results); the parent writes every marker and prints every
progress line. `--until PHASE` (collect, data, train,
eval) stops after that phase's stages; the next run resumes from the markers. Paths in markers are
relative to OUT, so a run folder can move between machines between such parts.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import functools
import json
import platform
import re
import shlex
import sys
import traceback
from pathlib import Path

from spd_apps.process_pool import cpu_count, parse_workers
from spd_apps.stage_markers import Stage, StageRunner
from spd_apps.study_collection import CollectJob, collect_in_processes
from spd_apps.study_plan import (
    SCALES,
    TARGET_SEED_BASE,
    StudyPlan,
    Variant,
    accepts_scene_config,
    get_scale,
    make_plan,
    rel_to,
    resize_scale,
    scene_flags,
    target_domain,
)

ACTIONS = ("run", "report", "plan")
PHASES = ("collect", "data", "train", "eval")
"""`--until` choices, in the order the study runs them."""
STUDY_JSON = "study.json"
"""The run's plan, domain and command line (OUT/study.json), written at every `run`."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "action", choices=ACTIONS, help="run the study, regenerate its report, or list its stages"
    )
    parser.add_argument("--scale", default="cpu", help=f"sizes: {', '.join(SCALES)} (default cpu)")
    parser.add_argument("--out", default="runs/study", help="run folder (default runs/study)")
    parser.add_argument(
        "--task",
        action="append",
        default=None,
        help="pre-training task (repeatable; default: every scripted task)",
    )
    parser.add_argument(
        "--eval-task",
        action="append",
        default=None,
        help="evaluation task (repeatable; default: the five of the paper that have a script)",
    )
    parser.add_argument(
        "--ablation-task",
        action="append",
        default=None,
        help="w/c ablation task (repeatable; default: the scale's count of the first evaluation tasks)",
    )
    parser.add_argument(
        "--results", default=None, metavar="PATH", help="results markdown to write (default OUT/results.md)"
    )
    parser.add_argument(
        "--workers",
        type=_workers_arg,
        default=1,
        metavar="N",
        help="processes side by side: collection and training stages, render and evaluation processes "
        "(default 1; auto or 0: every core of this machine's affinity mask)",
    )
    parser.add_argument(
        "--until",
        choices=PHASES,
        default=None,
        help="stop after this phase's stages (a later run resumes from the markers)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=None,
        metavar="FIELD=VALUE",
        help="resize the scale: any StudyScale field, e.g. --set eval_trials=30 (repeatable)",
    )


def _workers_arg(value: str) -> int:
    try:
        return parse_workers(value)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


# --- stage bodies (each returns the JSON result its marker keeps) -------------------------------------------


def build_and_render(
    episode_dirs: list[Path], dataset: Path, backend: str, root: Path, processes: int = 1
) -> dict:
    """`spd data build` over the episodes of `episode_dirs`, then `spd render` of the dataset in
    `processes` processes; paths in the result are relative to the run folder `root`."""
    import time

    from spd_data import TrainingFormatConfig, build_training_dataset, render_dataset

    paths = sorted(p for d in episode_dirs for p in d.glob("*.h5"))
    if not paths:
        raise RuntimeError(f"no episodes to build a dataset from in {', '.join(map(str, episode_dirs))}")
    t0 = time.perf_counter()
    report = build_training_dataset(paths, dataset, TrainingFormatConfig(image_stride=8))
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    image_steps = render_dataset(dataset, backend=backend, progress=False, processes=processes)
    render_s = time.perf_counter() - t0
    print(
        f"      {len(report.written) + len(report.kept)} episodes, {len(report.invalid)} invalid, "
        f"{report.cut_steps} contact-free steps cut, {image_steps} image steps rendered",
        flush=True,
    )
    return {
        "episodes": len(report.written) + len(report.kept),
        "invalid": [rel_to(p, root) for p in report.invalid],
        "cut_steps": report.cut_steps,
        "image_steps": image_steps,
        "build_s": build_s,
        "render_s": render_s,
        "commands": [
            shlex.join(["spd", "data", "build", "EPISODES", rel_to(dataset, root)]),
            shlex.join(["spd", "render", rel_to(dataset, root), "--backend", backend]),
        ],
    }


def model_flags(scale, variant: Variant) -> tuple[list[str], str]:
    """`spd train` flags of the scale's model and `variant`, and a sentence naming the configuration."""
    from spd_apps import cmd_train

    options = cmd_train.build_parser("spd train", "")._option_string_actions
    flags: list[str] = []
    if (
        scale.model == "experiment"
        and "--config" in options
        and "experiment" in (options["--config"].choices or ())
    ):
        flags += ["--config", "experiment"]
        what = "PolicyConfig.experiment() (`--config experiment`)"
    elif scale.model == "published":
        provider = options.get("--vision-provider")
        if provider is not None and "conv" in (provider.choices or ()):
            flags += ["--vision-provider", "conv"]
            what = "the published PolicyConfig() with the trainable conv encoder"
        else:
            what = "the published PolicyConfig() (its vision provider: needs DINOv3 weights from a user path)"
    else:
        flags.append("--small")
        what = "PolicyConfig.small() (`--small`)" + (
            "; spd-policy has no `--config experiment` yet" if scale.model == "experiment" else ""
        )
    chunk_flag = "--chunk-size" if "--chunk-size" in options else "--chunk"
    flags += ["--window", str(variant.window_steps), chunk_flag, str(variant.chunk_size)]
    return flags, what


def train(
    dataset: Path,
    run_dir: Path,
    steps: int,
    scale,
    variant: Variant,
    label: str,
    init_from: Path | None = None,
    root: Path | None = None,
) -> dict:
    """`spd train` (or `spd finetune --from` with `init_from`) of the scale's model; resumes from run_dir's
    last checkpoint. Returns the summary plus the parameter count and the command line; its paths are
    relative to the run folder `root` (default: the run folder's parent's parent, OUT)."""
    from spd_apps import cmd_train
    from spd_policy import Policy, count_parameters, train_config_from_args

    root = Path(root) if root is not None else Path(run_dir).parents[2]
    flags, what = model_flags(scale, variant)

    def argv_with(path) -> list[str]:
        argv = ["--dataset", path(dataset), "--run-dir", path(run_dir), "--task", label]
        argv += ["--steps", str(steps), *flags, "--log-every", str(scale.log_every)]
        argv += ["--ckpt-every", str(scale.ckpt_every), "--seed", "0"]
        if scale.batch_size is not None:
            argv += ["--batch-size", str(scale.batch_size)]
        loaders = scale.loader_workers if label == "pretrain" else scale.task_loader_workers
        if loaders:
            argv += ["--workers", str(loaders)]
        if init_from is not None:
            argv += ["--from", path(init_from)]
        return argv

    args = cmd_train.build_parser("spd train", "").parse_args(argv_with(str) + ["--quiet"])
    summary = cmd_train.run_training(args, "finetune" if init_from is not None else "train")
    cfg = train_config_from_args(args)
    params = count_parameters(Policy(cfg.model))
    print(
        f"      {summary['steps']} steps, final loss {summary['final_loss']:.4f}, {summary['steps_per_s']:.2f} steps/s"
    )
    return {
        **{k: summary[k] for k in ("steps", "final_loss", "steps_per_s")},
        "run_dir": rel_to(summary["run_dir"], root),
        "loss_csv": rel_to(summary["loss_csv"], root),
        "batch_size": cfg.batch_size,
        "params": params,
        "model": what,
        "variant": variant.name,
        "command": shlex.join(
            ["spd", "finetune" if init_from is not None else "train", *argv_with(lambda p: rel_to(p, root))]
        ),
    }


def evaluate(
    task: str,
    runs: dict[str, Path],
    out_dir: Path,
    scale,
    domain,
    root: Path,
    workers: int = 1,
    trials: int | None = None,
) -> dict:
    """spd-vr's `evaluate_policies` of the named runs on `task` in the target domain: `trials` (default
    `scale.eval_trials`) trials from `EVAL_SEED_BASE` (the same seeds for every policy), each the task's
    registered duration (capped at `scale.trial_cap_s`), spread over `workers` processes (each loads the policies once); paths
    in the result are relative to the run folder `root`."""
    from spd_hw import JointSpeedClamp
    from spd_policy import PolicyRuntime
    from spd_sim import tasks as task_registry
    from spd_vr import EVAL_SEED_BASE, EvalConfig, evaluate_policies

    duration_s = float(task_registry.get(task).target_duration_s)
    if scale.trial_cap_s is not None:
        duration_s = min(duration_s, scale.trial_cap_s)
    kwargs = {}
    if domain.scene_config is not None and accepts_scene_config(EvalConfig):
        kwargs["scene_config"] = domain.scene_config
    trials = scale.eval_trials if trials is None else trials
    config = EvalConfig(trials=trials, seed=EVAL_SEED_BASE, duration_s=duration_s, **kwargs)
    import torch

    device = "cuda" if torch.cuda.is_available() else "cpu"  # the published model wants its GPU
    policies = {name: functools.partial(PolicyRuntime.load, run, device=device) for name, run in runs.items()}

    def progress(done: int, total: int, name: str, r) -> None:
        print(
            f"      [{done}/{total}] {name} seed {r.seed}: best {r.stages_reached}/{r.max_score} ({r.wall_s:.1f} s)",
            flush=True,
        )

    report = evaluate_policies(
        policies,
        [task],
        config,
        clamp=JointSpeedClamp(),
        out_dir=out_dir,
        on_trial=progress,
        workers=workers,
    )
    applied = "scene_config" in kwargs
    domain_name = "target" if applied and domain.is_target else "source"
    return {
        "task": task,
        "domain": domain.description if applied else "source domain (EvalConfig takes no scene_config yet)",
        "duration_s": duration_s,
        "rows": [dataclasses.asdict(r) for r in report.rows],
        "trial_wall_s": sum(t["wall_s"] for t in report.trials),
        "sim_s": duration_s * len(report.trials),
        "eval_md": rel_to(report.md_path, root),
        "command": shlex.join(
            ["spd", "eval", *[f"--policy={n}={rel_to(p, root)}" for n, p in runs.items()], "--task", task]
            + [
                "--trials",
                str(trials),
                "--seed",
                str(EVAL_SEED_BASE),
                "--duration-s",
                f"{duration_s:g}",
            ]
            + (scene_flags(domain.scene_config) if domain_name == "target" else ["--domain", "source"])
            + ["--out", rel_to(out_dir, root)]
        ),
    }


# --- the study -------------------------------------------------------------------------------------------


def stage_count(plan: StudyPlan) -> int:
    n = len(plan.pretrain_tasks) + 2 * len(plan.eval_tasks) + 1
    for v in plan.variants:
        tasks = plan.eval_tasks if v.name == plan.variants[0].name else plan.ablation_tasks
        n += 1 + 3 * len(tasks)
    return n


def run_study(
    plan: StudyPlan,
    out: Path,
    results: Path,
    argv: list[str],
    *,
    workers: int = 1,
    until: str | None = None,
) -> int:
    """The study (module docstring) in OUT, `workers` processes side by side, stopping after the phase
    `until` (None: every phase)."""
    from spd_apps.study_report import write_results

    scale = plan.scale
    domain = target_domain()
    collect_domain_ok = accepts_scene_config(_run_scripted_episode())
    target_config = domain.scene_config if collect_domain_ok else None
    if domain.scene_config is not None and not collect_domain_ok:
        note = "spd-vr's run_scripted_episode takes no scene_config yet: target sets collected in the source domain"
    elif domain.scene_config is None:
        note = "target sets collected and evaluated in the source domain"
    else:
        note = ""
    out.mkdir(parents=True, exist_ok=True)
    study = {
        "scale": scale.to_dict(),
        "pretrain_tasks": list(plan.pretrain_tasks),
        "eval_tasks": list(plan.eval_tasks),
        "skipped_eval_tasks": list(plan.skipped_eval_tasks),
        "ablation_tasks": list(plan.ablation_tasks),
        "variants": [v.name for v in plan.variants],
        "target_domain": domain.description,
        "domain_note": note,
        "command": shlex.join(["spd", "experiment", *argv]),
        "workers": workers,
        "machine": f"{platform.node()}: {platform.processor() or platform.machine()}, "
        f"{cpu_count()} CPU cores, Python {platform.python_version()}",
        "started_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    (out / STUDY_JSON).write_text(json.dumps(study, indent=1))
    print(
        f"spd experiment: scale {scale.name}, {len(plan.pretrain_tasks)} pre-training tasks, "
        f"{len(plan.eval_tasks)} evaluation tasks, out {out}",
        flush=True,
    )
    print(f"      target domain: {domain.description}", flush=True)
    for t in plan.skipped_eval_tasks:
        print(f"      skipped: {t} has no scripted operator yet (no target set, not evaluated)", flush=True)
    if note:
        print(f"      note: {note}", flush=True)
    from spd_vr import EvalConfig

    eval_domain = (
        domain.description
        if domain.scene_config is not None and accepts_scene_config(EvalConfig)
        else "source"
    )
    stages = StageRunner(out, stage_count(plan))
    scale_keys = {
        "keep_failed": scale.keep_failed,
        "attempts_factor": scale.attempts_factor,
        "script_cap_s": scale.script_cap_s,
    }

    def stop_after(phase: str) -> int | None:
        if until != phase:
            return None
        path = write_results(out, results)
        print(
            f"spd experiment: stopped after the {phase} stages (--until {phase}): {len(stages.ran)} stage(s) "
            f"run, {len(stages.skipped)} skipped; partial results in {path}; rerun to go on"
        )
        return 0

    # 1-2: collection, the attempts of every set side by side with --workers (`spd_apps.study_collection`)
    pre_dirs = [out / "episodes" / "pretrain" / task for task in plan.pretrain_tasks]
    target_all = {task: out / "episodes" / "target" / task for task in plan.eval_tasks}
    collect_stages = [
        Stage(
            f"collect-pretrain-{task}",
            {"task": task, "episodes": scale.pretrain_episodes, "seed": 0, "domain": "source", **scale_keys},
            CollectJob(task, scale.pretrain_episodes, 0, d, scale, None, out),
            f"{scale.pretrain_episodes} scripted episodes, source domain",
            (d,),
        )
        for task, d in zip(plan.pretrain_tasks, pre_dirs, strict=True)
    ]
    collect_stages += [
        Stage(
            f"collect-target-{task}",
            {
                "task": task,
                "episodes": scale.target_episodes,
                "seed": TARGET_SEED_BASE,
                "domain": domain.description if target_config is not None else "source",
                **scale_keys,
            },
            CollectJob(task, scale.target_episodes, TARGET_SEED_BASE, d, scale, target_config, out),
            f"{scale.target_episodes} scripted episodes, "
            + ("target domain" if target_config is not None else "source domain (no target domain yet)"),
            (d,),
        )
        for task, d in target_all.items()
    ]
    collected = stages.run_all(collect_stages, workers, run=collect_in_processes)
    target_dirs = {}
    for (task, d), got in zip(target_all.items(), collected[len(pre_dirs) :], strict=True):
        if got["kept"]:
            target_dirs[task] = d
        else:
            print(f"      {task}: no target episode kept: not fine-tuned or evaluated", flush=True)
    if len(target_dirs) < len(plan.eval_tasks):  # the rest of the study runs on the tasks with target data
        study["no_target_data"] = [t for t in plan.eval_tasks if t not in target_dirs]
        (out / STUDY_JSON).write_text(json.dumps(study, indent=1))
        plan = dataclasses.replace(
            plan,
            eval_tasks=tuple(t for t in plan.eval_tasks if t in target_dirs),
            ablation_tasks=tuple(t for t in plan.ablation_tasks if t in target_dirs),
        )
        stages.total = stages.k + stage_count(plan) - len(plan.pretrain_tasks) - len(target_dirs)
        if not plan.eval_tasks:
            raise RuntimeError("no evaluation task has target episodes: nothing to fine-tune or evaluate")
    if (rc := stop_after("collect")) is not None:
        return rc

    # 3: data, one set after the other, each rendered by `workers` processes
    from spd_apps.stage_markers import read_markers

    def upstream(*names: str) -> dict[str, str]:
        markers = read_markers(out)
        return {n: markers[n]["config_hash"] for n in names if n in markers}

    pre_ds = out / "datasets" / "pretrain"
    stages.run(
        "data-pretrain",
        {
            "from": upstream(*[f"collect-pretrain-{t}" for t in plan.pretrain_tasks]),
            "backend": scale.render_backend,
        },
        lambda: build_and_render(pre_dirs, pre_ds, scale.render_backend, out, workers),
        title="build + render the pre-training set",
        outputs=[pre_ds],
    )
    target_ds = {}
    for task in plan.eval_tasks:
        ds = out / "datasets" / "target" / task
        stages.run(
            f"data-target-{task}",
            {"from": upstream(f"collect-target-{task}"), "backend": scale.render_backend},
            lambda task=task, ds=ds: build_and_render(
                [target_dirs[task]], ds, scale.render_backend, out, workers
            ),
            title=f"build + render the {task} target set",
            outputs=[ds],
        )
        target_ds[task] = ds
    if (rc := stop_after("data")) is not None:
        return rc

    # 4-7: every variant's pre-training side by side, then every fine-tune and from-scratch training, then
    # the evaluations (the main variant on every task first, then the ablation), trials side by side
    def pre_run(v: Variant) -> Path:
        return out / "policies" / v.name / "pretrain"

    def run_of(v: Variant, kind: str, task: str) -> Path:
        return out / "policies" / v.name / f"{kind}-{task}"

    def tasks_of(v: Variant) -> tuple[str, ...]:
        return plan.eval_tasks if v == plan.variants[0] else plan.ablation_tasks

    model_keys = {"model": scale.model, "batch_size": scale.batch_size}
    side_by_side = max(1, min(workers, len(plan.variants)))  # pre-trainings at once: loaders shared out
    pre_scale = dataclasses.replace(
        scale, loader_workers=scale.loader_workers and max(1, scale.loader_workers // side_by_side)
    )
    stages.run_all(
        [
            Stage(
                f"pretrain-{v.name}",
                {
                    "from": upstream("data-pretrain"),
                    "steps": scale.pretrain_steps,
                    "variant": v.name,
                    **model_keys,
                },
                functools.partial(
                    train, pre_ds, pre_run(v), scale.pretrain_steps, pre_scale, v, "pretrain", None, out
                ),
                f"pre-train one multi-task policy ({v.name}, {scale.pretrain_steps} steps)",
                (pre_run(v),),
            )
            for v in plan.variants
        ],
        workers,
    )
    steps = scale.finetune_steps
    training = []
    for v in plan.variants:
        for task in tasks_of(v):
            base = {"data": upstream(f"data-target-{task}"), "steps": steps, "variant": v.name, **model_keys}
            ft_run, sc_run = run_of(v, "finetune", task), run_of(v, "scratch", task)
            training += [
                Stage(
                    f"finetune-{v.name}-{task}",
                    {**base, "from": upstream(f"pretrain-{v.name}")},
                    functools.partial(train, target_ds[task], ft_run, steps, scale, v, task, pre_run(v), out),
                    f"fine-tune on {task} ({steps} steps)",
                    (ft_run,),
                ),
                Stage(
                    f"scratch-{v.name}-{task}",
                    base,
                    functools.partial(train, target_ds[task], sc_run, steps, scale, v, task, None, out),
                    f"from scratch on {task} (same set, same steps)",
                    (sc_run,),
                ),
            ]
    stages.run_all(training, workers)
    if (rc := stop_after("train")) is not None:
        return rc
    for v in plan.variants:
        trials = scale.eval_trials
        if v != plan.variants[0] and scale.ablation_trials is not None:
            trials = scale.ablation_trials
        for task in tasks_of(v):
            runs = {"fine-tuned": run_of(v, "finetune", task), "scratch": run_of(v, "scratch", task)}
            ev_dir = out / "eval" / v.name / task
            stages.run(
                f"eval-{v.name}-{task}",
                {
                    "policies": upstream(f"finetune-{v.name}-{task}", f"scratch-{v.name}-{task}"),
                    "trials": trials,
                    "trial_cap_s": scale.trial_cap_s,
                    "domain": eval_domain,
                },
                lambda task=task, runs=runs, ev_dir=ev_dir, trials=trials: evaluate(
                    task, runs, ev_dir, scale, domain, out, workers, trials
                ),
                title=f"closed-loop evaluation on {task}, {trials} trials per policy",
                outputs=[ev_dir],
            )
            write_results(out, results)  # partial results after every evaluation
    path = write_results(out, results)
    print(f"spd experiment: {len(stages.ran)} stage(s) run, {len(stages.skipped)} skipped; results in {path}")
    return 0


def _run_scripted_episode():
    from spd_vr import run_scripted_episode

    return run_scripted_episode


def print_plan(plan: StudyPlan) -> None:
    s = plan.scale
    print(f"scale {s.name}: {json.dumps(s.to_dict())}")
    print(f"pre-training tasks ({len(plan.pretrain_tasks)}): {', '.join(plan.pretrain_tasks)}")
    print(f"evaluation tasks ({len(plan.eval_tasks)}): {', '.join(plan.eval_tasks)}")
    for t in plan.skipped_eval_tasks:
        print(f"skipped (no script yet): {t}")
    print(
        f"ablation tasks: {', '.join(plan.ablation_tasks) or 'none'}; variants: {', '.join(v.name for v in plan.variants)}"
    )
    print(f"target domain: {target_domain().description}")
    print(f"{stage_count(plan)} stages")


_FRAME = re.compile(r'File "([^"]+)", line (\d+), in (\S+)')
_CHAINED = re.compile(
    r"\n(?:The above exception was the direct cause|During handling of the above exception)"
)


def raised_at(e: BaseException) -> str:
    """Where the error `e` began, as "FILE:LINE in FUNCTION": the last frame of the traceback of the
    innermost exception of its `__cause__` chain. An error re-raised from a worker process
    (multiprocessing's pools, concurrent.futures) has its worker's traceback as text in `__cause__.tb`; of
    that text the first traceback counts (the worker's own innermost error). "unknown" without a frame."""
    root = e
    while root.__cause__ is not None:
        root = root.__cause__
    text = getattr(root, "tb", None)
    if isinstance(text, str):
        frames = _FRAME.findall(_CHAINED.split(text)[0])
        if frames:
            file, line, func = frames[-1]
            return f"{file}:{line} in {func}"
    tb = traceback.extract_tb(root.__traceback__) if root.__traceback__ is not None else []
    if not tb and root is not e:
        tb = traceback.extract_tb(e.__traceback__) if e.__traceback__ is not None else []
    return f"{tb[-1].filename}:{tb[-1].lineno} in {tb[-1].name}" if tb else "unknown"


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    results = Path(args.results) if args.results else out / "results.md"
    if args.action == "report":
        from spd_apps.study_report import write_results

        if not (out / STUDY_JSON).exists():
            raise FileNotFoundError(
                f"{out} holds no study ({STUDY_JSON} missing): run `spd experiment run --out {out}` first"
            )
        print(f"spd experiment report: {write_results(out, results)}")
        return 0
    scale = resize_scale(get_scale(args.scale), args.set or [])
    plan = make_plan(scale, args.task, args.eval_task, args.ablation_task)
    if args.action == "plan":
        print_plan(plan)
        return 0
    argv = ["run", "--scale", args.scale, "--out", str(out)]
    for flag, values in (
        ("--set", args.set),
        ("--task", args.task),
        ("--eval-task", args.eval_task),
        ("--ablation-task", args.ablation_task),
    ):
        for v in values or []:
            argv += [flag, v]
    if args.results:
        argv += ["--results", args.results]
    if args.workers != 1:
        argv += ["--workers", str(args.workers)]
    try:
        rc = run_study(plan, out, results, argv, workers=args.workers, until=args.until)  # argv: no --until
    except Exception as e:  # `spd` prints the message alone: name where it was raised first
        sys.stdout.flush()
        print(f"spd experiment: {type(e).__name__} raised at {raised_at(e)}", file=sys.stderr, flush=True)
        raise
    sys.stdout.flush()
    return rc
