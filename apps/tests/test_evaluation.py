"""Evaluation bookkeeping: stage fractions, the table files, the plot; the joint-speed clamp."""

from __future__ import annotations

import numpy as np

from spd_apps.closed_loop import JointSpeedClamp, RolloutResult
from spd_apps.evaluation import plot_stages, summarize, write_table


def _trial(seed: int, best: int) -> RolloutResult:
    return RolloutResult("jenga_tower_extract", seed, best, 3, best, best >= 1, 240, 0.0, 1.0, None)


def test_stage_fractions_count_trials_reaching_each_stage(tmp_path):
    results = [_trial(0, 0), _trial(1, 1), _trial(2, 2), _trial(3, 1)]
    row = summarize("p", "jenga_tower_extract", results, ("pushed out", "pulled free", "on top"))
    assert row.stage_fractions == [0.75, 0.25, 0.0]
    assert row.success_rate == 0.75 and row.mean_score == 1.0
    csv_path, md_path = write_table([row], tmp_path)
    assert (
        csv_path.read_text()
        .splitlines()[1]
        .startswith("p,jenga_tower_extract,4,0.750,1.000,3,0.750,0.250,0.000")
    )
    assert "| p | jenga_tower_extract | 4 | 75% |" in md_path.read_text()
    png = plot_stages([row], tmp_path / "stages.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_speed_clamp_limits_each_joint_step():
    clamp = JointSpeedClamp(arm_rad_s=3.0, hand_rad_s=6.0)
    prev = np.zeros(56)
    out = clamp.apply(np.full(56, 1.0), prev, 1 / 30)
    assert np.allclose(out[:6], 0.1) and np.allclose(out[6:28], 0.2)
    small = np.full(56, 0.01)
    assert np.array_equal(clamp.apply(small, prev, 1 / 30), small)
