"""Evaluation protocol: per-task durations, held-out seeds shared by every policy, rates and progress with
standard errors and 95 % intervals (checked against independent computations), the tables, the plot."""

from __future__ import annotations

import csv
import importlib.util
import math
import statistics

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spd_sim import UnknownNameError
from spd_vr._errors import InvalidConfigError
from spd_vr._eval_statistics import Z_95, mean_estimate, rate_estimate, wilson_interval
from spd_vr._evaluation import EVAL_SEED_BASE, EvalConfig, eval_row, evaluate_policies, plot_eval, write_table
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


def _wilson_by_roots(k: int, n: int, z: float) -> tuple[float, float]:
    """Independent Wilson interval: the p where |p_hat - p| = z sqrt(p (1 - p) / n), a quadratic in p."""
    p_hat = k / n
    a = 1 + z * z / n
    b = -(2 * p_hat + z * z / n)
    c = p_hat * p_hat
    roots = np.sort(np.real(np.roots([a, b, c])))
    return float(roots[0]), float(roots[1])


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 400).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_interval_solves_the_score_equation(kn):
    k, n = kn
    low, high = wilson_interval(k, n)
    ref = _wilson_by_roots(k, n, Z_95)
    assert low == pytest.approx(max(0.0, ref[0]), abs=1e-9) and high == pytest.approx(
        min(1.0, ref[1]), abs=1e-9
    )
    assert 0.0 <= low <= k / n <= high <= 1.0


@pytest.mark.parametrize("n", [1, 5, 20, 100])
def test_wilson_interval_at_zero_and_all_successes(n):
    z2 = Z_95**2
    assert wilson_interval(0, n) == pytest.approx((0.0, z2 / (n + z2)), abs=1e-12)
    assert wilson_interval(n, n) == pytest.approx((n / (n + z2), 1.0), abs=1e-12)
    for k in (0, n):  # the rate's SE vanishes at the boundaries; the interval does not
        e = rate_estimate(k, n)
        assert e.se == 0.0 and e.high - e.low > 0.0


def test_wilson_interval_matches_a_published_value():
    # 15 of 20: Wilson 95 % interval [0.5313, 0.8881] (e.g. Newcombe 1998, table I method 3 style)
    assert wilson_interval(15, 20) == pytest.approx((0.5313, 0.8881), abs=1e-4)


def test_rates_refuse_impossible_counts():
    for k, n in ((1, 0), (-1, 3), (4, 3)):
        with pytest.raises(InvalidConfigError, match="successes"):
            wilson_interval(k, n)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.integers(0, 8), min_size=2, max_size=60))
def test_progress_se_is_the_sample_sd_over_root_n(best):
    x = [b / 8 for b in best]
    e = mean_estimate(x)
    se = statistics.stdev(x) / math.sqrt(len(x))
    assert e.value == pytest.approx(statistics.fmean(x)) and e.se == pytest.approx(se, abs=1e-12)
    assert e.low == pytest.approx(max(0.0, e.value - Z_95 * se)) and e.high == pytest.approx(
        min(1.0, e.value + Z_95 * se)
    )


def test_progress_of_one_trial_has_no_standard_error():
    e = mean_estimate([0.5])
    assert e.value == 0.5 and math.isnan(e.se) and math.isnan(e.low)


def test_rows_hold_rates_progress_and_stage_rates_with_intervals(tmp_path):
    results = [_trial(EVAL_SEED_BASE + i, b) for i, b in enumerate([0, 1, 2, 1])]
    row = eval_row("p", "jenga_tower_extract", results, duration_s=60.0)
    assert row.stage_fractions == [0.75, 0.25, 0.0]
    assert row.stage_names == list(JENGA_STAGES)
    # success counts the stage reached at some tick, not the score at the end (0 for every trial here)
    assert row.successes == 3 and row.success_rate == 0.75 and row.mean_score == 1.0
    assert row.success.se == pytest.approx(math.sqrt(0.75 * 0.25 / 4))
    assert (row.success.low, row.success.high) == pytest.approx(_wilson_by_roots(3, 4, Z_95))
    assert row.progress.value == pytest.approx(1 / 3)
    assert row.progress.se == pytest.approx(statistics.stdev([0, 1 / 3, 2 / 3, 1 / 3]) / 2)
    assert (row.stage_rates[2].low, row.stage_rates[2].high) == pytest.approx((0.0, Z_95**2 / (4 + Z_95**2)))
    assert row.held_out and row.seeds == [EVAL_SEED_BASE + i for i in range(4)]
    csv_path, md_path = write_table([row], tmp_path)
    with csv_path.open() as f:
        line = next(csv.DictReader(f))
    assert line["success_rate"] == "0.7500" and line["success_se"] == f"{math.sqrt(0.75 * 0.25 / 4):.4f}"
    assert line["progress"] == "0.3333" and line["held_out"] == "1" and line["duration_s"] == "60"
    assert line["stage_3_rate"] == "0.0000" and float(line["stage_3_ci95_high"]) > 0.3
    md = md_path.read_text()
    assert "| p | jenga_tower_extract | 4 (2147483648..2147483651) | 60 | 75% ± 22 [30, 95] |" in md
    assert "75% (pushed out)" in md
    if importlib.util.find_spec("matplotlib") is None:  # the plot needs the plot extra
        with pytest.raises(ImportError, match=r"spd-vr\[plot\]"):
            plot_eval([row], tmp_path / "stages.png")
        return
    png = plot_eval(
        [row, eval_row("q", "jenga_tower_extract", results[:1], duration_s=60.0)], tmp_path / "s.png"
    )
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_seeds_below_the_held_out_base_are_flagged(tmp_path):
    row = eval_row("p", "t", [_trial(EVAL_SEED_BASE - 1, 1, task="t"), _trial(EVAL_SEED_BASE, 1, task="t")])
    assert not row.held_out
    _, md = write_table([row], tmp_path)
    assert "NOT held out" in md.read_text()


def test_trials_without_stage_names_get_numbered_stages():
    row = eval_row("p", "t", [_trial(0, 1, task="t", max_score=2, stages=())])
    assert row.stage_names == ["stage 1", "stage 2"] and row.stage_fractions == [1.0, 0.0]


def test_trial_durations_come_from_the_task_registry():
    config = EvalConfig()
    assert config.trial_duration_s("bottles_toss_in_bin") == 60.0
    assert config.trial_duration_s("mugs_hang_mug") == 45.0
    assert EvalConfig(duration_s=2.0).trial_duration_s("bottles_toss_in_bin") == 2.0
    with pytest.raises(UnknownNameError, match="bottles_toss_in_bin"):
        config.trial_duration_s("bottles")


@pytest.mark.parametrize(
    "kwargs, match", [({"trials": 0}, "trials"), ({"duration_s": 0.0}, "duration_s"), ({"seed": -1}, "seed")]
)
def test_eval_config_rejects_bad_settings(kwargs, match):
    with pytest.raises(InvalidConfigError, match=match):
        EvalConfig(**kwargs)


class _NoClamp:
    def safe_command(self, a_rad, prev_rad, dt_s):
        return np.asarray(a_rad), 0


def test_each_task_runs_its_registered_duration_on_the_same_seeds_for_every_policy(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib", reason="evaluate_policies draws the stage plot: spd-vr[plot]")
    from spd_vr import _evaluation

    calls = []

    def fake_rollout(policy, task, seed, *, clamp, duration_s, record_path, scene_config):
        calls.append((policy, task, seed, duration_s))
        return _trial(seed, 1, task=task, max_score=4, stages=())

    monkeypatch.setattr(_evaluation, "rollout", fake_rollout)
    report = evaluate_policies(
        {"a": "A", "b": "B"},
        ["bottles_toss_in_bin", "mugs_hang_mug"],
        EvalConfig(trials=3),
        clamp=_NoClamp(),
        out_dir=tmp_path,
    )
    durations = {task: d for _, task, _, d in calls}
    assert durations == {"bottles_toss_in_bin": 60.0, "mugs_hang_mug": 45.0}
    for task in durations:
        seeds = {p: [s for q, t, s, _ in calls if (q, t) == (p, task)] for p in "AB"}
        assert seeds["A"] == seeds["B"] == [EVAL_SEED_BASE + i for i in range(3)]
    assert [r.duration_s for r in report.rows] == [60.0, 45.0, 60.0, 45.0]
    with pytest.raises(UnknownNameError, match="bottles_toss_in_bin"):
        evaluate_policies({"a": "A"}, ["bottles"], EvalConfig(trials=1), clamp=_NoClamp(), out_dir=tmp_path)
