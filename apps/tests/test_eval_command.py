"""`spd eval`'s evaluation (`cmd_eval.evaluate`): a closed loop in sim per trial, the report in the paper's
format (rates and progress with standard errors and 95 % intervals), held-out seeds shared by the policies."""

from __future__ import annotations

import csv
import json

from spd_sim import HoldPolicy
from spd_vr import EVAL_SEED_BASE


def test_spd_eval_reports_rates_and_progress_with_intervals_on_shared_held_out_seeds(tmp_path):
    from spd_apps.cmd_eval import evaluate

    a, b = HoldPolicy(), HoldPolicy()
    rows, csv_path, md_path, png = evaluate(
        {"a": a, "b": b}, ["cups_pyramid"], 2, None, 0.1, tmp_path, record=False, quiet=True
    )
    trials = json.loads((tmp_path / "trials.json").read_text())
    assert [t["seed"] for t in trials] == [EVAL_SEED_BASE, EVAL_SEED_BASE + 1] * 2
    assert all(t["n_ticks"] == 6 for t in trials)  # --duration-s 0.1 at 60 Hz
    assert a.resets == b.resets == 2
    assert all(r.max_score == 8 and r.successes == 0 and r.held_out for r in rows)
    with csv_path.open() as f:
        line = next(csv.DictReader(f))
    assert line["success_rate"] == "0.0000" and line["success_se"] == "0.0000"
    assert float(line["success_ci95_high"]) > 0.5  # Wilson upper end at 0 of 2
    assert "| a | cups_pyramid | 2 (" in md_path.read_text()
    assert png.stat().st_size > 0


def test_spd_eval_baseline_scores_the_hold_still_policy_beside_the_others(tmp_path, capsys):
    """`spd eval --baseline` alone: the `hold` row on the held-out seeds; a `--policy` may not take its name."""
    from spd_apps.cli import main

    out = tmp_path / "eval"
    argv = ["eval", "--baseline", "--task", "cups_pyramid", "--trials", "1", "--duration-s", "0.1"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    trials = json.loads((out / "trials.json").read_text())
    assert [(t["policy"], t["seed"]) for t in trials] == [("hold", EVAL_SEED_BASE)]
    assert "| hold | cups_pyramid | 1 (" in capsys.readouterr().out
    assert main([*argv, "--policy", f"hold={tmp_path}", "--out", str(out)]) == 2
    assert "'hold' is the --baseline row's" in capsys.readouterr().err
    assert main(["eval", "--task", "cups_pyramid", "--out", str(out)]) == 2
    assert "or --baseline" in capsys.readouterr().err
