"""`spd experiment run --scale smoke` end to end on one task, resume, the report, and the stage markers."""

from __future__ import annotations

import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spd_apps import cli
from spd_apps.stage_markers import StageRunner, config_hash, read_markers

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
    assert "smoke, cpu, paper" in capsys.readouterr().err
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
