"""Evaluation bookkeeping: stage fractions, the table files, the plot."""

from __future__ import annotations

import pytest

from spd_vr._evaluation import EvalConfig, plot_stages, summarize, write_table
from spd_vr._policy_rollout import RolloutResult

JENGA_STAGES = ("pushed out", "pulled free", "on top")


def _trial(seed: int, best: int) -> RolloutResult:
    return RolloutResult(
        "jenga_tower_extract", seed, best, 3, best, best >= 1, 240, 0.0, 1.0, None, JENGA_STAGES
    )


def test_stage_fractions_count_trials_reaching_each_stage(tmp_path):
    results = [_trial(0, 0), _trial(1, 1), _trial(2, 2), _trial(3, 1)]
    row = summarize("p", "jenga_tower_extract", results)
    assert row.stage_fractions == [0.75, 0.25, 0.0]
    assert row.stage_names == list(JENGA_STAGES)
    assert row.success_rate == 0.75 and row.mean_score == 1.0
    csv_path, md_path = write_table([row], tmp_path)
    assert (
        csv_path.read_text()
        .splitlines()[1]
        .startswith("p,jenga_tower_extract,4,0.750,1.000,3,0.750,0.250,0.000")
    )
    assert "| p | jenga_tower_extract | 4 | 75% | 1.00 / 3 | 75% (pushed out) |" in md_path.read_text()
    png = plot_stages([row], tmp_path / "stages.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_trials_without_stage_names_get_numbered_stages():
    row = summarize("p", "t", [RolloutResult("t", 0, 1, 2, 1, True, 10, 0.0, 0.1, None)])
    assert row.stage_names == ["stage 1", "stage 2"] and row.stage_fractions == [1.0, 0.0]


def test_eval_config_rejects_no_trials():
    with pytest.raises(ValueError, match="trials"):
        EvalConfig(trials=0)
