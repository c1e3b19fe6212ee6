"""The scripted cup operator takes the nests apart with a top claw and builds the pyramid (rubric `cup_stacking`):
its first set-down scores the first stage, and its plan puts every cup where the rubric counts it."""

from __future__ import annotations

import numpy as np
import pytest

from spd_vr._scripted.cups import (
    CLAW_YAW_RAD,
    CLAW_YAW_SPREAD_RAD,
    ROW_PITCH_M,
    cup_geometry,
    cups_pyramid,
    nests,
    pyramid_plan,
    together,
)
from spd_vr._scripted.operator import Operator

SEED = 0
"""The left nest is the anchor; its top cup is set down at the row's front end at ~11 s (stage 1)."""


@pytest.fixture(scope="module")
def scene_op():
    from spd_sim import tasks

    scene, _ = tasks.reset_task("cups_pyramid", seed=SEED)
    return scene, Operator(scene, np.random.default_rng([SEED, 7919]))


def test_the_first_cup_set_down_stands_mouth_down_and_scores_the_first_stage(tmp_path):
    from spd_data import read_sim_episode, validate_episode
    from spd_vr._scripted import run_scripted_episode, script_for

    assert script_for("cups_pyramid") is cups_pyramid
    result = run_scripted_episode("cups_pyramid", SEED, tmp_path, max_duration_s=12.0)
    assert result.max_score == 8
    assert result.stages_reached >= 1, result  # a cup off a nest, mouth down on the table, nothing over it
    validate_episode(result.path)
    ep = read_sim_episode(result.path)
    assert ep.n_ticks == result.n_ticks
    assert ep.contact.any() and not ep.contact[0].any()


def test_nests_are_found_bottom_cup_first(scene_op):
    _scene, op = scene_op
    geo = cup_geometry(op)
    found = nests(op, geo)
    assert sorted(len(g) for g in found) == [3, 3]
    for g in found:
        z = [op.body_pose(c)[0][2] for c in g]
        assert z == sorted(z)
        np.testing.assert_allclose(z[0], geo.level_m, atol=2e-3)  # the bottom cup stands on the table


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_the_plan_puts_each_cup_where_the_rubric_counts_it(seed):
    from spd_sim import make_rubric, tasks

    scene, _ = tasks.reset_task("cups_pyramid", seed=seed)
    op = Operator(scene, np.random.default_rng([seed, 7919]))
    geo = cup_geometry(op)
    plan = pyramid_plan(op, geo)
    anchor = op.body_pose(plan.anchor[0])[0]
    for end in plan.row_ends:
        gap = np.linalg.norm((end - anchor)[:2])
        assert ROW_PITCH_M[0] - 1e-9 <= gap <= ROW_PITCH_M[1] + 1e-9
        np.testing.assert_allclose(end[2], anchor[2])
    for middle, end in zip(plan.middles, plan.row_ends, strict=True):
        np.testing.assert_allclose(middle, 0.5 * (anchor + end) + [0.0, 0.0, geo.level_m])
    np.testing.assert_allclose(plan.top, anchor + [0.0, 0.0, 2 * geo.level_m])
    assert abs(plan.yaw_rad["right"] - CLAW_YAW_RAD) <= CLAW_YAW_SPREAD_RAD
    assert abs(plan.yaw_rad["left"] + CLAW_YAW_RAD) <= CLAW_YAW_SPREAD_RAD
    # The rubric's support window holds every planned upper cup: an upper cup's axis is this far from each of
    # its two supports.
    lo, hi = make_rubric("cup_stacking", scene).support_dist_m
    for middle, end in zip(plan.middles, plan.row_ends, strict=True):
        for support in (anchor, end):
            assert lo < np.linalg.norm((middle - support)[:2]) < hi
    for middle in plan.middles:
        assert lo < np.linalg.norm((plan.top - middle)[:2]) < hi


def test_the_plan_varies_with_the_seed():
    from spd_sim import tasks

    plans = []
    for seed in range(6):
        scene, _ = tasks.reset_task("cups_pyramid", seed=seed)
        op = Operator(scene, np.random.default_rng([seed, 7919]))
        plans.append(pyramid_plan(op, cup_geometry(op)))
    assert len({p.anchor_hand for p in plans}) == 2
    assert len({bool(p.row_ends[0][0] > p.row_ends[1][0]) for p in plans}) == 2  # which end first


def test_together_steps_each_hand_once_per_tick_until_both_are_done():
    ticks: list[tuple[str, int]] = []

    def hand(name: str, n: int):
        for k in range(n):
            ticks.append((name, k))
            yield

    n_yields = sum(1 for _ in together(hand("a", 3), hand("b", 1)))
    assert n_yields == 3
    assert ticks == [("a", 0), ("b", 0), ("a", 1), ("a", 2)]
