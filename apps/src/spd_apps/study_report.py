"""results.md of an `spd experiment` run, generated from its folder alone (OUT/study.json + stage markers).

    write_results(Path("runs/study"), Path("docs/results.md"))     figures in docs/results_figures/

Sections: the main comparison (pre-trained + fine-tuned vs from scratch, per task: normalized progress
mean +- SE with its 95 % interval, success k/n with its Wilson interval, the paper's numbers beside them),
per-stage rates, the w/c ablation in both regimes, the fine-tuning loss curves (one PNG per task), an
automatic reading (difference in progress and its 95 % interval), the data (scripted success per task and
set), model size / steps / wall time per training, the cost per stage with the extrapolation of the full
protocol on the same machine, and the exact command line of every stage. Stages not finished yet are
listed as pending, so a partial run reports what it has.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from spd_apps.stage_markers import read_markers
from spd_apps.study_plan import EVAL_TASKS, PAPER_PROGRESS_PCT, SCALES, TARGET_SEED_BASE

Z_95 = 1.959963984540054
POLICIES = (("fine-tuned", "pre-trained + fine-tuned"), ("scratch", "from scratch"))
"""Evaluation policy name -> its label in the tables."""


def _pct(e: dict) -> str:
    """An Estimate dict as `45 ± 11 [26, 66]` (percent)."""
    if e["se"] is None or math.isnan(e["se"]):
        return f"{100 * e['value']:.0f} (n=1)"
    return f"{100 * e['value']:.0f} ± {100 * e['se']:.0f} [{100 * e['low']:.0f}, {100 * e['high']:.0f}]"


def _success(row: dict) -> str:
    s = row["success"]
    return f"{row['successes']}/{row['trials']} [{100 * s['low']:.0f}, {100 * s['high']:.0f}]"


def in_run(out: Path, path: str) -> Path:
    """A path a marker records, on this machine: relative to the run folder `out` (what markers write), or
    absolute / relative to the working directory as markers of earlier versions wrote it."""
    p = Path(path)
    if p.is_absolute() or (not (out / p).exists() and p.exists()):
        return p
    return out / p


def _rows(marker: dict | None) -> dict[str, dict]:
    """policy name -> EvalRow dict of an eval stage marker (empty when the stage has not finished)."""
    return {} if marker is None else {r["policy"]: r for r in marker["result"]["rows"]}


def _difference(a: dict, b: dict) -> tuple[float, float, float] | None:
    """Difference in progress a - b with its normal 95 % interval (independent trials), or None."""
    if any(x["progress"]["se"] is None or math.isnan(x["progress"]["se"]) for x in (a, b)):
        return None
    d = a["progress"]["value"] - b["progress"]["value"]
    se = math.hypot(a["progress"]["se"], b["progress"]["se"])
    if se == 0:  # every trial of both scored the same (e.g. all 0): the normal interval says nothing
        return None
    return d, d - Z_95 * se, d + Z_95 * se


def plot_losses(curves: dict[str, Path], title: str, path: Path) -> Path | None:
    """One PNG: the loss.csv of each named run (step vs flow-matching loss); None without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    for label, csv_path in curves.items():
        if not csv_path.exists():
            continue
        with csv_path.open() as f:
            rows = list(csv.DictReader(f))
        ax.plot(
            [int(r["step"]) for r in rows], [float(r["loss"]) for r in rows], marker="o", ms=2, label=label
        )
    ax.set_xlabel("fine-tuning step")
    ax.set_ylabel("training flow-matching loss")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _main_table(study: dict, markers: dict, main: str) -> list[str]:
    lines = [
        "| task | trials per policy (seeds) | s / trial | pre-trained + fine-tuned: progress % | success | "
        "from scratch: progress % | success | difference in progress, points [95 % CI] | paper SPD / BC progress % |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for task in study["eval_tasks"]:
        rows = _rows(markers.get(f"eval-{main}-{task}"))
        paper = PAPER_PROGRESS_PCT.get(task)
        paper_text = f"{paper[0]:.1f} / {paper[1]:.1f}" if paper else "-"
        if not rows:
            status = "no target data" if task in study.get("no_target_data", []) else "pending"
            lines.append(f"| {task} | {status} | | | | | | | {paper_text} |")
            continue
        ft, sc = rows["fine-tuned"], rows["scratch"]
        diff = _difference(ft, sc)
        diff_text = (
            "-" if diff is None else f"{100 * diff[0]:+.0f} [{100 * diff[1]:+.0f}, {100 * diff[2]:+.0f}]"
        )
        seeds = f"{ft['trials']} ({ft['seeds'][0]}..{ft['seeds'][-1]})"
        lines.append(
            f"| {task} | {seeds} | {ft['duration_s']:g} | {_pct(ft['progress'])} | {_success(ft)} | "
            f"{_pct(sc['progress'])} | {_success(sc)} | {diff_text} | {paper_text} |"
        )
    return lines


def _stage_table(study: dict, markers: dict, main: str) -> list[str]:
    lines = [
        "| task | policy | rate of trials reaching each rubric stage, % [Wilson 95 % CI] |",
        "|---|---|---|",
    ]
    for task in study["eval_tasks"]:
        for name, label in POLICIES:
            row = _rows(markers.get(f"eval-{main}-{task}")).get(name)
            if row is None:
                continue
            stages = ", ".join(
                f"{stage}: {100 * e['value']:.0f} [{100 * e['low']:.0f}, {100 * e['high']:.0f}]"
                for stage, e in zip(row["stage_names"], row["stage_rates"], strict=False)
            )
            lines.append(f"| {task} | {label} | {stages} |")
    return lines


def _ablation_table(study: dict, markers: dict) -> list[str]:
    tasks = study["ablation_tasks"]
    if not tasks:
        return ["No ablation at this scale."]
    head = "| w | c | regime | " + " | ".join(f"{t} progress %" for t in tasks) + " | mean progress % |"
    lines = [head, "|---|---|---|" + "---|" * (len(tasks) + 1)]
    for v in sorted(study["variants"], key=lambda n: (int(n[1:].split("c")[0]), int(n.split("c")[1]))):
        w, c = v[1:].split("c")
        for name, label in POLICIES:
            cells, values = [], []
            for t in tasks:
                row = _rows(markers.get(f"eval-{v}-{t}")).get(name)
                cells.append("pending" if row is None else _pct(row["progress"]))
                if row is not None:
                    values.append(row["progress"]["value"])
            mean = f"{100 * sum(values) / len(values):.0f}" if len(values) == len(tasks) else "-"
            lines.append(f"| {w} | {c} | {label} | " + " | ".join(cells) + f" | {mean} |")
    return lines


def _variant_configs(out: Path, markers: dict) -> list[str]:
    """What each variant's model was, read from its pre-trained checkpoint (window, chunk, executed actions)."""
    lines = []
    for name, m in markers.items():
        if not name.startswith("pretrain-"):
            continue
        from spd_policy import CheckpointError, resolve_checkpoint

        try:
            path = resolve_checkpoint(in_run(out, m["result"]["run_dir"])) / "config.json"
            model = json.loads(path.read_text())["train"]["model"]
        except (OSError, LookupError, ValueError, CheckpointError):  # a run folder moved or cleaned: no line
            continue
        lines.append(
            f"* `{name.removeprefix('pretrain-')}`: attention window {model['attn_window_steps']} steps, chunks of "
            f"{model['chunk_size']} actions of which {model.get('execute_steps', '?')} are executed before the "
            f"next denoising, {model['seq_steps']}-step training windows."
        )
    return lines


def _reading(out: Path, study: dict, markers: dict, main: str) -> list[str]:
    lines = []
    for task in study["eval_tasks"]:
        rows = _rows(markers.get(f"eval-{main}-{task}"))
        if not rows:
            continue
        diff = _difference(rows["fine-tuned"], rows["scratch"])
        n = rows["fine-tuned"]["trials"]
        if diff is None:
            same = rows["fine-tuned"]["progress"]["value"], rows["scratch"]["progress"]["value"]
            lines.append(
                f"* {task}: {n} trial(s) per policy, progress {100 * same[0]:.0f} % vs {100 * same[1]:.0f} % with no "
                "spread (every trial the same score, or one trial): no interval; the protocol cannot tell."
            )
            continue
        d, lo, hi = (100 * x for x in diff)
        if lo > 0:
            verdict = "pre-training helps (the interval excludes 0)"
        elif hi < 0:
            verdict = "pre-training hurts (the interval excludes 0)"
        else:
            verdict = "not distinguishable (the interval includes 0)"
        small = "" if n >= 50 else f"; {n} trials per policy, below the protocol's 50"
        lines.append(
            f"* {task}: fine-tuned minus scratch {d:+.0f} points of progress [{lo:+.0f}, {hi:+.0f}]: {verdict}{small}."
        )
    for task in study["eval_tasks"]:
        ft, sc = markers.get(f"finetune-{main}-{task}"), markers.get(f"scratch-{main}-{task}")
        if ft is None or sc is None:
            continue
        first_last = []
        for m in (ft, sc):
            with in_run(out, m["result"]["loss_csv"]).open() as f:
                losses = [float(r["loss"]) for r in csv.DictReader(f)]
            first_last.append((losses[0], losses[-1]) if losses else (math.nan, math.nan))
        (f0, f1), (s0, s1) = first_last
        lower = "lower" if f0 < s0 and f1 < s1 else "not lower at both ends"
        lines.append(
            f"* {task} training loss, pre-trained vs scratch: first logged {f0:.3f} vs {s0:.3f}, last {f1:.3f} vs "
            f"{s1:.3f} ({lower}; on the target set itself, one seed)."
        )
    return lines or ["* No evaluation has finished yet."]


def _data_table(study: dict, markers: dict) -> list[str]:
    lines = [
        "| set | task | domain | kept / attempts | scripted success | seeds |",
        "|---|---|---|---|---|---|",
    ]
    for kind, tasks in (("pretrain", study["pretrain_tasks"]), ("target", study["eval_tasks"])):
        for task in tasks:
            m = markers.get(f"collect-{kind}-{task}")
            if m is None:
                lines.append(f"| {kind} | {task} | | pending | | |")
                continue
            r, domain = m["result"], m["config"]["domain"]
            rate = f"{r['successes']}/{r['attempts']}" if r["attempts"] else "-"
            seeds = f"{r['seeds'][0]}..{r['seeds'][1]}" if r["seeds"] else "-"
            lines.append(
                f"| {kind} | {task} | {'source' if kind == 'pretrain' or domain == 'source' else 'target'} | {r['kept']} / {r['attempts']} | {rate} | {seeds} |"
            )
    return lines


def _training_table(markers: dict) -> list[str]:
    lines = [
        "| stage | model | parameters | batch | steps | final loss | steps / s | wall s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, m in markers.items():
        if not name.startswith(("pretrain-", "finetune-", "scratch-")):
            continue
        r = m["result"]
        lines.append(
            f"| {name} | {r['model']} | {r['params']['total'] / 1e6:.2f} M | {r['batch_size']} | {r['steps']} | "
            f"{r['final_loss']:.4f} | {r['steps_per_s']:.2f} | {m['wall_s']:.0f} |"
        )
    return lines


def _costs(study: dict, markers: dict) -> tuple[list[str], list[str]]:
    """The measured cost per stage kind and the extrapolation of the paper-scale protocol on this machine."""
    kinds: dict[str, dict[str, float]] = {}
    for name, m in markers.items():
        kind = "-".join(name.split("-")[:2]) if name.startswith(("collect", "data")) else name.split("-")[0]
        k = kinds.setdefault(kind, {"stages": 0, "wall_s": 0.0})
        k["stages"] += 1
        k["wall_s"] += m["wall_s"]
    lines = ["| stage kind | stages finished | wall s | per unit |", "|---|---|---|---|"]
    unit: dict[str, float] = {}
    collects = [m["result"] for n, m in markers.items() if n.startswith("collect-")]
    if collects:
        attempts = sum(r["attempts"] for r in collects)
        unit["s_per_attempt"] = sum(r["attempt_wall_s"] for r in collects) / max(attempts, 1)
        unit["attempts_per_kept"] = attempts / max(sum(r["kept"] for r in collects), 1)
        unit["wall_per_sim_s_script"] = sum(r["attempt_wall_s"] for r in collects) / max(
            sum(r["sim_s"] for r in collects), 1e-9
        )
    datas = [m["result"] for n, m in markers.items() if n.startswith("data-")]
    if datas:
        images = sum(r["image_steps"] for r in datas)
        unit["s_per_image_step"] = sum(r["render_s"] for r in datas) / max(images, 1)
        unit["image_steps_per_episode"] = images / max(sum(r["episodes"] for r in datas), 1)
        unit["build_s_per_episode"] = sum(r["build_s"] for r in datas) / max(
            sum(r["episodes"] for r in datas), 1
        )
    trains = [m for n, m in markers.items() if n.startswith(("pretrain-", "finetune-", "scratch-"))]
    if trains:
        unit["s_per_train_step"] = sum(m["wall_s"] for m in trains) / max(
            sum(m["result"]["steps"] for m in trains), 1
        )
    evals = [m["result"] for n, m in markers.items() if n.startswith("eval-")]
    if evals:
        unit["wall_per_sim_s_eval"] = sum(r["trial_wall_s"] for r in evals) / max(
            sum(r["sim_s"] for r in evals), 1e-9
        )
    per_unit = {
        "collect-pretrain": f"{unit.get('s_per_attempt', math.nan):.1f} s per scripted attempt (all sets), "
        f"{unit.get('wall_per_sim_s_script', math.nan):.2f} s per simulated s",
        "collect-target": "as above",
        "data-pretrain": f"{unit.get('s_per_image_step', math.nan):.3f} s per rendered image step (3 cameras), "
        f"{unit.get('build_s_per_episode', math.nan):.2f} s build per episode",
        "data-target": "as above",
        "pretrain": f"{unit.get('s_per_train_step', math.nan):.2f} s per training step (all trainings)",
        "finetune": "as above",
        "scratch": "as above",
        "eval": f"{unit.get('wall_per_sim_s_eval', math.nan):.2f} s per simulated s of closed-loop trial",
    }
    for kind, k in kinds.items():
        lines.append(f"| {kind} | {k['stages']} | {k['wall_s']:.0f} | {per_unit.get(kind, '')} |")
    lines.append(
        f"| **total** | {sum(k['stages'] for k in kinds.values())} | {sum(k['wall_s'] for k in kinds.values()):.0f} | |"
    )
    extra = []
    if {"s_per_attempt", "s_per_image_step", "s_per_train_step", "wall_per_sim_s_eval"} <= unit.keys():
        paper = SCALES["paper"]
        n_pre, n_eval = len(study["pretrain_tasks"]), len(EVAL_TASKS)
        n_abl = paper.ablation_tasks
        episodes = paper.pretrain_episodes * n_pre + paper.target_episodes * n_eval
        collect_s = episodes * unit["attempts_per_kept"] * unit["s_per_attempt"]
        data_s = episodes * (
            unit["image_steps_per_episode"] * unit["s_per_image_step"] + unit["build_s_per_episode"]
        )
        trainings_ft = 2 * n_eval + 2 * n_abl * 3
        train_steps = paper.pretrain_steps * 4 + paper.finetune_steps * trainings_ft
        train_s = train_steps * unit["s_per_train_step"]
        from spd_sim import tasks as task_registry

        mean_duration = sum(float(task_registry.get(t).target_duration_s) for t in EVAL_TASKS) / n_eval
        eval_s = (
            paper.eval_trials * (2 * n_eval + 2 * n_abl * 3) * mean_duration * unit["wall_per_sim_s_eval"]
        )
        h = 3600.0
        extra = [
            f"The paper-scale protocol (`--scale paper`: {paper.pretrain_episodes} episodes x {n_pre} pre-training "
            f"tasks, {paper.target_episodes} x {n_eval} target tasks, {paper.pretrain_steps} pre-training steps x 4 "
            f"variants, {paper.finetune_steps} steps x {trainings_ft} fine-tuning/scratch runs, {paper.eval_trials} "
            f"trials x {2 * n_eval + 6 * n_abl} policy-task pairs of {mean_duration:.0f} s on average) at the "
            "per-unit costs measured above, on this machine with this run's model:",
            "",
            "| stage | estimate |",
            "|---|---|",
            f"| collection | {collect_s / h:.1f} h |",
            f"| build + render (CPU) | {data_s / h:.1f} h |",
            f"| training ({train_steps} steps at this run's model size) | {train_s / h:.1f} h |",
            f"| evaluation | {eval_s / h:.1f} h |",
            f"| **total** | **{(collect_s + data_s + train_s + eval_s) / h:.0f} h** |",
            "",
            "The published 222 M model's training step is far slower on a CPU than this run's; on a GPU see "
            "spd-policy's README (training step figures) and spd-data's (Warp rendering). Collection and "
            "evaluation scale with the number of processes run side by side (one trial per core).",
        ]
    return lines, extra


def write_results(out: str | Path, results: str | Path | None = None) -> Path:
    """Write results.md (default OUT/results.md) and its figures (`<results stem>_figures/`) from a run folder."""
    out = Path(out)
    results = Path(results) if results else out / "results.md"
    study = json.loads((out / "study.json").read_text())
    found = read_markers(out)
    order = [n for n in _expected_stages(study) if n in found]
    markers = {n: found[n] for n in order + sorted(set(found) - set(order))}  # in the order the study runs
    main = study["variants"][0]
    fig_dir = results.parent / f"{results.stem}_figures"
    scale = study["scale"]
    lines = [
        "# Results: pre-training in sim, fine-tuning in the target domain (issue 19)",
        "",
        f"Generated by `spd experiment report --out {out}` from the run made by `{study['command']}` "
        f"(started {study['started_utc']}; {study['machine']}). Scale `{scale['name']}`.",
        "",
        f"* Target domain: {study['target_domain']}."
        + (f" Note: {study['domain_note']}." if study.get("domain_note") else ""),
        f"* Pre-training set: the scripted operator on {len(study['pretrain_tasks'])} tasks "
        f"({', '.join(study['pretrain_tasks'])}), source domain, {scale['pretrain_episodes']} kept episodes each "
        f"(seeds from 0). Target sets: {scale['target_episodes']} kept episodes per evaluation task (seeds from "
        f"{TARGET_SEED_BASE}). Scripted success decides what is kept"
        + (" (smoke scale: failed attempts kept too)." if scale["keep_failed"] else "."),
        "* Policies: the same architecture either fine-tuned from the multi-task pre-trained checkpoint or trained "
        f"from scratch on the same target set for the same {scale['finetune_steps']} steps "
        f"(pre-training {scale['pretrain_steps']} steps). Main comparison: w=32, c=8 (`{main}`).",
        f"* Evaluation: spd-vr's `evaluate_policies`, {scale['eval_trials']} closed-loop trials per policy and task "
        + (
            f"({scale['ablation_trials']} for the ablation's other w/c cells) "
            if scale.get("ablation_trials") is not None
            else ""
        )
        + "on held-out seeds (from 2**31, the same for every policy), each the task's registered duration"
        + (f" capped at {scale['trial_cap_s']:g} s" if scale["trial_cap_s"] else "")
        + ", scored by spd-sim's task rubric; progress = best score / max score.",
    ]
    for t in study["skipped_eval_tasks"]:
        lines.append(f"* Skipped: `{t}` has no scripted operator yet (no target set, not evaluated).")
    for t in study.get("no_target_data", []):
        lines.append(
            f"* Skipped: `{t}`: no scripted target episode succeeded (see Data), not fine-tuned or evaluated."
        )
    lines += ["", "## Pre-trained + fine-tuned vs from scratch", ""]
    lines += [
        "Progress: mean ± SE [normal 95 % interval], in %. Success: successes / trials [Wilson 95 % interval]. "
        "The paper's column is its real-robot average progress (SPD w=32 c=8 / BC), for reference only.",
        "",
    ]
    lines += _main_table(study, markers, main)
    lines += ["", "### Per-stage rates", ""] + _stage_table(study, markers, main)
    lines += [
        "",
        "## The w/c ablation",
        "",
        "Progress mean ± SE [95 % interval], in %, per regime and task.",
        "",
    ]
    lines += _ablation_table(study, markers) + [""] + _variant_configs(out, markers)
    lines += ["", "## Fine-tuning loss: pre-trained vs from scratch", ""]
    for task in study["eval_tasks"]:
        ft = markers.get(f"finetune-{main}-{task}")
        sc = markers.get(f"scratch-{main}-{task}")
        if ft is None or sc is None:
            lines.append(f"* {task}: pending")
            continue
        png = plot_losses(
            {
                "pre-trained + fine-tuned": in_run(out, ft["result"]["loss_csv"]),
                "from scratch": in_run(out, sc["result"]["loss_csv"]),
            },
            f"{task}: training loss ({main})",
            fig_dir / f"loss_{task}.png",
        )
        if png is None:
            lines.append(f"* {task}: matplotlib missing, no figure (loss.csv: {ft['result']['loss_csv']})")
        else:
            lines.append(f"![{task} loss]({png.relative_to(results.parent).as_posix()})")
    lines += ["", "## Reading", ""] + _reading(out, study, markers, main)
    lines += ["", "## Data", ""] + _data_table(study, markers)
    lines += ["", "## Model size, steps, wall time", ""] + _training_table(markers)
    cost_lines, extrapolation = _costs(study, markers)
    lines += ["", "## Cost per stage", ""] + cost_lines + [""] + extrapolation
    lines += [
        "",
        "## Commands",
        "",
        "The whole study:",
        "",
        "```",
        study["command"],
        "```",
        "",
        "Each stage, as the equivalent single command (paths relative to the run folder: run them from "
        "inside it; markers of earlier versions: paths as run). `--domain target --actuation follower` "
        "of `spd script` and `spd eval` is the study's target domain named at the top "
        f"({study['target_domain']}).",
        "",
        "```",
    ]
    for name, m in markers.items():
        r = m["result"]
        for cmd in r.get("commands", [r["command"]] if "command" in r else []):
            if (
                name.startswith("collect-target-")
                and m["config"]["domain"] != "source"
                and "--domain" not in cmd
            ):
                cmd += " --domain target"  # markers written before the command named the domain
            if (
                "--domain target" in cmd
                and "--actuation" not in cmd
                and "actuation" in study["target_domain"]
            ):
                cmd += " --actuation follower"  # markers written before the command named the actuation
            lines.append(f"# {name}\n{cmd}")
    lines += ["```", ""]
    done = set(markers)
    pending = [n for n in _expected_stages(study) if n not in done]
    lines += [
        "## Status",
        "",
        f"{len(done)} stage(s) finished, {len(pending)} pending"
        + (": " + ", ".join(pending) if pending else "."),
        "",
    ]
    results.parent.mkdir(parents=True, exist_ok=True)
    results.write_text("\n".join(lines))
    return results


def _expected_stages(study: dict) -> list[str]:
    names = [f"collect-pretrain-{t}" for t in study["pretrain_tasks"]]
    names += [f"collect-target-{t}" for t in study["eval_tasks"]]
    evaluated = [t for t in study["eval_tasks"] if t not in study.get("no_target_data", [])]
    ablated = [t for t in study["ablation_tasks"] if t in evaluated]
    names += ["data-pretrain"] + [f"data-target-{t}" for t in evaluated]
    for i, v in enumerate(study["variants"]):
        names.append(f"pretrain-{v}")
        for t in evaluated if i == 0 else ablated:
            names += [f"finetune-{v}-{t}", f"scratch-{v}-{t}", f"eval-{v}-{t}"]
    return names
