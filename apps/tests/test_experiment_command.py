"""`spd experiment run --scale smoke` end to end on one task, resume, the report, and the stage markers; the
same study with `--workers 2` in two parts (`--until data`, then the rest) gives the serial stage results."""

from __future__ import annotations

import contextlib
import functools
import io
import json
import shutil

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spd_apps import cli
from spd_apps.process_pool import cpu_count, parse_workers
from spd_apps.stage_markers import Stage, StageRunner, config_hash, read_markers
from spd_apps.study_plan import SCALES, StudyError, resize_scale

TASK = "mugs_hang_mug"
SMOKE = ["--scale", "smoke", "--task", TASK, "--eval-task", TASK]


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    """One smoke study (1 pre-training task = the evaluation task, the whole w/c ablation on it)."""
    out = tmp_path_factory.mktemp("study") / "run"
    assert cli.main(["experiment", "run", *SMOKE, "--out", str(out)]) == 0
    return out


def expected_stages() -> list[str]:
    names = [f"collect-pretrain-{TASK}", f"collect-target-{TASK}", "data-pretrain", f"data-target-{TASK}"]
    for v in ("w32c8", "w1c8", "w1c32", "w32c32"):
        names += [f"pretrain-{v}", f"finetune-{v}-{TASK}", f"scratch-{v}-{TASK}", f"eval-{v}-{TASK}"]
    return names


def test_smoke_study_finishes_every_stage_with_a_marker(smoke_run):
    markers = read_markers(smoke_run)
    assert sorted(markers) == sorted(expected_stages())
    evaluation = markers[f"eval-w32c8-{TASK}"]["result"]
    assert [r["policy"] for r in evaluation["rows"]] == ["fine-tuned", "scratch"]
    assert evaluation["rows"][0]["seeds"] == evaluation["rows"][1]["seeds"]  # the same held-out seeds
    assert evaluation["rows"][0]["held_out"]
    target = markers[f"collect-target-{TASK}"]["result"]
    pretrain = markers[f"collect-pretrain-{TASK}"]["result"]
    assert target["seeds"][0] > pretrain["seeds"][-1]  # target seeds disjoint from pre-training
    ft = markers[f"finetune-w32c8-{TASK}"]["result"]
    assert ft["command"].startswith("spd finetune ") and "--from" in ft["command"]
    assert ft["steps"] == 3 and ft["params"]["total"] > 0


def test_results_md_holds_the_tables_plots_and_commands(smoke_run):
    text = (smoke_run / "results.md").read_text()
    for heading in (
        "## Pre-trained + fine-tuned vs from scratch",
        "### Per-stage rates",
        "## The w/c ablation",
        "## Fine-tuning loss: pre-trained vs from scratch",
        "## Model size, steps, wall time",
        "## Cost per stage",
        "## Commands",
    ):
        assert heading in text, heading
    main_rows = [line for line in text.splitlines() if line.startswith(f"| {TASK} | 1 (")]
    assert len(main_rows) == 1 and "93.3 / 80.0" in main_rows[0]  # the paper's numbers beside ours
    ablation_rows = [line for line in text.splitlines() if line.startswith(("| 1 | ", "| 32 | "))]
    assert len(ablation_rows) == 8  # 4 variants x 2 regimes
    png = smoke_run / "results_figures" / f"loss_{TASK}.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"![{TASK} loss](results_figures/loss_{TASK}.png)" in text
    assert "spd experiment run --scale smoke" in text
    assert "0 pending" in text


def test_rerun_skips_every_finished_stage(smoke_run, capsys):
    before = {n: m["finished_utc"] for n, m in read_markers(smoke_run).items()}
    capsys.readouterr()
    assert cli.main(["experiment", "run", *SMOKE, "--out", str(smoke_run)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("skipped") >= len(expected_stages())
    assert "0 stage(s) run" in printed and "done in" not in printed
    assert {n: m["finished_utc"] for n, m in read_markers(smoke_run).items()} == before


def test_report_regenerates_results_and_lists_pending_stages(smoke_run, tmp_path):
    marker = smoke_run / "stages" / f"eval-w1c8-{TASK}.json"
    saved = marker.read_text()
    marker.unlink()
    try:
        results = tmp_path / "docs" / "results.md"
        assert cli.main(["experiment", "report", "--out", str(smoke_run), "--results", str(results)]) == 0
        text = results.read_text()
        assert f"1 pending: eval-w1c8-{TASK}" in text
        assert (tmp_path / "docs" / "results_figures" / f"loss_{TASK}.png").exists()
    finally:
        marker.write_text(saved)


def test_unknown_scale_and_task_name_the_choices(tmp_path, capsys):
    assert cli.main(["experiment", "run", "--scale", "huge", "--out", str(tmp_path)]) == 2
    assert "smoke, cpu, device, paper" in capsys.readouterr().err
    assert cli.main(["experiment", "plan", "--task", "no_such_task"]) == 2
    assert "scripted tasks:" in capsys.readouterr().err
    assert cli.main(["experiment", "report", "--out", str(tmp_path / "empty")]) == 2
    assert "holds no study" in capsys.readouterr().err


def test_stage_runs_once_per_config_and_redoes_a_changed_one(tmp_path):
    calls = []
    output = tmp_path / "stage-output"

    def body():
        assert not output.exists() or calls  # a changed config starts from an empty output
        output.mkdir(exist_ok=True)
        (output / f"file{len(calls)}").write_text("x")
        calls.append(1)
        return {"n": len(calls)}

    lines = []
    runner = StageRunner(tmp_path, total=3, log=lines.append)
    assert runner.run("s", {"a": 1}, body, outputs=[output]) == {"n": 1}
    assert runner.run("s", {"a": 1}, body, outputs=[output]) == {"n": 1}  # skipped: same config
    assert len(calls) == 1 and "skipped" in lines[-1]
    assert runner.run("s", {"a": 2}, body, outputs=[output]) == {"n": 2}  # changed: redone
    assert sorted(p.name for p in output.iterdir()) == ["file1"]  # the old output was deleted first
    marker = json.loads((tmp_path / "stages" / "s.json").read_text())
    assert marker["config_hash"] == config_hash({"a": 2}) and marker["result"] == {"n": 2}


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.text(max_size=5), st.integers() | st.text(max_size=5), max_size=6))
def test_config_hash_ignores_key_order_and_sees_every_value(config):
    reordered = dict(reversed(list(config.items())))
    assert config_hash(reordered) == config_hash(config)
    assert config_hash({**config, "extra-key": 1}) != config_hash(config)


# --- --workers, --until, --set ------------------------------------------------------------------------------

PARALLEL = [*SMOKE, "--set", "ablation_tasks=0", "--workers", "2"]
WALL_CLOCK = {"attempt_wall_s", "build_s", "render_s", "steps_per_s", "trial_wall_s", "wall_s"}
"""Result fields that measure time, not outcomes: they differ between any two runs."""


def _run(argv: list[str]) -> str:
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert cli.main(["experiment", "run", *argv]) == 0
    return printed.getvalue()


@pytest.fixture(scope="module")
def parallel_run(tmp_path_factory):
    """The main variant of the smoke study with two workers: first `--until data`, then (the target
    collection's marker removed, as if it had been interrupted after its last attempt) the rest."""
    out = tmp_path_factory.mktemp("parallel") / "run"
    first = _run([*PARALLEL, "--until", "data", "--out", str(out)])
    after_data = read_markers(out)
    (out / "stages" / f"collect-target-{TASK}.json").unlink()
    second = _run([*PARALLEL, "--out", str(out)])
    return out, after_data, first, second


def _outcome(value):
    if isinstance(value, dict):
        return {k: _outcome(v) for k, v in value.items() if k not in WALL_CLOCK}
    if isinstance(value, list):
        return [_outcome(v) for v in value]
    return value


def test_two_workers_give_the_serial_stage_results(smoke_run, parallel_run):
    out, *_ = parallel_run
    serial, parallel = read_markers(smoke_run), read_markers(out)
    main = [n for n in expected_stages() if "w32c8" in n or n.startswith(("collect", "data"))]
    assert sorted(parallel) == sorted(main)
    for name in main:
        assert parallel[name]["config_hash"] == serial[name]["config_hash"], name
        assert _outcome(parallel[name]["result"]) == _outcome(serial[name]["result"]), name
    trials = [
        _outcome(json.loads((run / "eval" / "w32c8" / TASK / "trials.json").read_text()))
        for run in (smoke_run, out)
    ]
    assert trials[0] == trials[1] and len(trials[0]) == 2


def test_until_stops_after_its_phase_and_the_rerun_resumes_the_interrupted_stage(parallel_run):
    out, after_data, first, second = parallel_run
    assert sorted(after_data) == sorted(expected_stages()[:4])  # collection and data only
    assert "stopped after the data stages (--until data)" in first
    assert f"      {TASK} seed 0: score" in first  # each attempt's line, from the parent
    assert f"collect-target-{TASK}: 1 scripted episodes, target domain (resuming earlier work) ..." in second
    resumed = read_markers(out)[f"collect-target-{TASK}"]
    assert (
        resumed["resumed"]
        and resumed["result"]["attempts"] == after_data[f"collect-target-{TASK}"]["result"]["attempts"]
    )
    assert f"data-target-{TASK}: build + render the {TASK} target set -- done earlier" in second
    assert "[2/2] " in second and "seed 2147483648" in second  # trial progress, from the parent
    assert f"finetune-w32c8-{TASK} | 3 steps" in second


def test_markers_hold_paths_relative_to_the_run_folder_so_it_can_move(parallel_run, tmp_path):
    out, *_ = parallel_run
    for marker in (out / "stages").glob("*.json"):
        assert str(out) not in marker.read_text(), marker.name
    moved = tmp_path / "elsewhere" / "run"
    shutil.copytree(out, moved)
    assert cli.main(["experiment", "report", "--out", str(moved)]) == 0
    text = (moved / "results.md").read_text()
    assert (moved / "results_figures" / f"loss_{TASK}.png").read_bytes()[:4] == b"\x89PNG"
    assert "* `w32c8`: attention window 32 steps" in text  # read from the moved checkpoint
    assert f"--run-dir policies/w32c8/finetune-{TASK}" in text


def test_workers_values_are_counts_or_auto(capsys):
    assert parse_workers("3") == 3 and parse_workers("auto") == parse_workers("0") == cpu_count() >= 1
    for bad in ("-1", "two", "1.5", ""):
        with pytest.raises(ValueError, match="positive number of processes, or 'auto'"):
            parse_workers(bad)
    with pytest.raises(SystemExit) as e:
        cli.main(["experiment", "run", *SMOKE, "--workers", "-2"])
    assert e.value.code == 2 and "--workers must be a positive number" in capsys.readouterr().err


def test_set_resizes_a_scale_field_and_names_the_fields():
    device = SCALES["device"]
    assert (device.pretrain_episodes, device.target_episodes, device.eval_trials, device.batch_size) == (
        4,
        8,
        50,
        32,
    )
    resized = resize_scale(
        device, ["eval_trials=30", "trial_cap_s=none", "keep_failed=true", "attempts_factor=2"]
    )
    assert (resized.eval_trials, resized.trial_cap_s, resized.keep_failed, resized.attempts_factor) == (
        30,
        None,
        True,
        2.0,
    )
    assert resized.pretrain_steps == device.pretrain_steps and resize_scale(device, []) is device
    with pytest.raises(StudyError, match=r"FIELD one of: pretrain_episodes \(int\)"):
        resize_scale(device, ["trials=3"])
    with pytest.raises(StudyError, match="eval_trials takes a value of type int"):
        resize_scale(device, ["eval_trials=many"])
    with pytest.raises(StudyError, match="FIELD=VALUE"):
        resize_scale(device, ["eval_trials"])


def test_parallel_stages_write_the_finished_markers_before_a_failure_is_raised(tmp_path):
    runner = StageRunner(tmp_path, total=2, log=lambda line: None)
    stages = [
        Stage("ok", {"a": 1}, functools.partial(dict, n=1)),
        Stage("fails", {"a": 2}, functools.partial(dict, "x")),  # dict("x"): ValueError in the worker
    ]
    with pytest.raises(ValueError, match="dictionary update sequence"):
        runner.run_all(stages, workers=2)
    assert sorted(read_markers(tmp_path)) == ["ok"] and runner.ran == ["ok"]
    assert read_markers(tmp_path)["ok"]["result"] == {"n": 1}
