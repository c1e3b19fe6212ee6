"""The second cups script (`cups_stack_two_threes`): each hand turns its nest into a small pyramid (rubric
`cup_pyramids_of_three`); both hands' first set-downs score the first two stages, and the plan puts every
cup where the rubric counts it."""

from __future__ import annotations

import numpy as np
import pytest

from spd_vr._scripted.cups import CLAW_YAW_RAD, CLAW_YAW_SPREAD_RAD, ROW_PITCH_M, cup_geometry
from spd_vr._scripted.cups_more import ROW_TURN_RAD, cups_two_pyramids, small_pyramid_plans
from spd_vr._scripted.operator import Operator

SEED = 3
"""Both hands set their nest's top cup down beside it by ~11 s (stages 1 and 2)."""
FIRST_SET_DOWNS_S = 12.0


def plans_for(seed: int):
    from spd_sim import tasks

    scene, _ = tasks.reset_task("cups_stack_two_threes", seed=seed)
    op = Operator(scene, np.random.default_rng([seed, 7919]))
    return scene, op, small_pyramid_plans(op, cup_geometry(op))


def test_both_hands_first_set_downs_stand_beside_their_nests_and_record_a_valid_episode(tmp_path):
    from spd_data import read_sim_episode, validate_episode
    from spd_vr._scripted import run_scripted_episode, script_for

    assert script_for("cups_stack_two_threes") is cups_two_pyramids
    result = run_scripted_episode("cups_stack_two_threes", SEED, tmp_path, max_duration_s=FIRST_SET_DOWNS_S)
    assert result.max_score == 8
    assert result.stages_reached >= 2, result  # two cups mouth down on the table, nothing over them
    validate_episode(result.path)
    ep = read_sim_episode(result.path)
    assert ep.n_ticks == result.n_ticks
    assert np.asarray(ep.contact).any(axis=0).all()  # both hands took a cup


@pytest.mark.parametrize("seed", [0, 1, 5])
def test_each_hand_builds_on_its_own_nest_and_the_rubric_counts_the_planned_pyramid(seed):
    from spd_sim import make_rubric

    scene, op, plans = plans_for(seed)
    geo = cup_geometry(op)
    lo, hi = make_rubric("cup_pyramids_of_three", scene).support_dist_m
    assert [p.side for p in plans] == ["right", "left"]
    for plan in plans:
        bottom = op.body_pose(plan.nest[0])[0]
        out = 1.0 if plan.side == "left" else -1.0
        assert np.sign(bottom[1]) == out  # the nest on the hand's own side
        step = plan.beside_m - bottom
        assert ROW_PITCH_M[0] - 1e-9 <= np.linalg.norm(step[:2]) <= ROW_PITCH_M[1] + 1e-9
        assert step[2] == pytest.approx(0.0)
        assert out * step[1] >= -1e-9  # never towards the other nest
        turn = np.arctan2(abs(step[1]), abs(step[0]))
        assert ROW_TURN_RAD[0] - 1e-9 <= turn <= ROW_TURN_RAD[1] + 1e-9
        assert abs(plan.yaw_rad + out * CLAW_YAW_RAD) <= CLAW_YAW_SPREAD_RAD
        middle = 0.5 * (bottom + plan.beside_m) + [0.0, 0.0, geo.level_m]
        for support in (bottom, plan.beside_m):
            assert lo < np.linalg.norm((middle - support)[:2]) < hi
    # The two pyramids' bottom pairs keep clear of each other (their mouths ~9.4 cm across).
    right, left = plans
    gap = min(
        np.linalg.norm((a - b)[:2])
        for a in (op.body_pose(right.nest[0])[0], right.beside_m)
        for b in (op.body_pose(left.nest[0])[0], left.beside_m)
    )
    assert gap > 0.12


def test_the_plan_varies_with_the_seed():
    fronts, late = set(), set()
    for seed in range(6):
        _scene, op, plans = plans_for(seed)
        for p in plans:
            fronts.add((p.side, bool(p.beside_m[0] > op.body_pose(p.nest[0])[0][0])))
            if p.delay_s > 0:
                late.add(p.side)
    assert len(fronts) == 4  # each hand puts its pair to the front on some seeds and to the back on others
    assert late == {"left", "right"}
