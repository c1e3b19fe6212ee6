"""Evaluation bookkeeping: stage fractions, the table files, the plot."""

from __future__ import annotations

import importlib.util

import pytest

from spd_vr._evaluation import EvalConfig, eval_row, plot_stages, write_table
from spd_vr._trial import TrialResult

JENGA_STAGES = ("pushed out", "pulled free", "on top")


def _trial(seed: int, best: int, task: str = "jenga_tower_extract", max_score: int = 3, stages=JENGA_STAGES):
    """A policy trial whose best score was `best` and whose score fell back to 0 by the end."""
    return TrialResult(
        task=task,
        seed=seed,
        score=0,
        max_score=max_score,
        stages_reached=best,
        success=False,
        reached_success=best >= 1,
        n_ticks=480,
        wall_s=1.0,
        path=None,
        stage_names=stages,
        n_steps=240,
    )


def test_stage_fractions_count_trials_reaching_each_stage(tmp_path):
    results = [_trial(0, 0), _trial(1, 1), _trial(2, 2), _trial(3, 1)]
    row = eval_row("p", "jenga_tower_extract", results)
    assert row.stage_fractions == [0.75, 0.25, 0.0]
    assert row.stage_names == list(JENGA_STAGES)
    # success counts the stage reached at some tick, not the score at the end (0 for every trial here)
    assert row.success_rate == 0.75 and row.mean_score == 1.0
    csv_path, md_path = write_table([row], tmp_path)
    assert (
        csv_path.read_text()
        .splitlines()[1]
        .startswith("p,jenga_tower_extract,4,0.750,1.000,3,0.750,0.250,0.000")
    )
    assert "| p | jenga_tower_extract | 4 | 75% | 1.00 / 3 | 75% (pushed out) |" in md_path.read_text()
    if importlib.util.find_spec("matplotlib") is None:  # the stage plot needs the plot extra
        with pytest.raises(ImportError, match=r"spd-vr\[plot\]"):
            plot_stages([row], tmp_path / "stages.png")
        return
    png = plot_stages([row], tmp_path / "stages.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_trials_without_stage_names_get_numbered_stages():
    row = eval_row("p", "t", [_trial(0, 1, task="t", max_score=2, stages=())])
    assert row.stage_names == ["stage 1", "stage 2"] and row.stage_fractions == [1.0, 0.0]


def test_eval_config_rejects_no_trials():
    with pytest.raises(ValueError, match="trials"):
        EvalConfig(trials=0)
