"""The second scripted task of the mugs and bottles scenes: `mugs_move_across` (the mug operator's top claw
carries the mug across the midline and sets it down) and `bottles_stand_on_mark` (the two-palm clamp carries
a bottle onto the mark); each reaches rubric stage 1 on one seed and records a valid episode, and the
operator's choices vary with the seed (seeds 0-39: see apps/README)."""

from __future__ import annotations

import numpy as np
import pytest

from spd_vr._scripted import SCRIPTS, scripted_tasks
from spd_vr._scripted.bottles_more import bottle_on_mark
from spd_vr._scripted.mugs_more import AcrossPlan, mug_across

SEEDS = {"mugs_move_across": 1, "bottles_stand_on_mark": 3}
"""One seed per task on which the script lifts the object (rubric stage 1) and sets it down in its goal."""


def test_both_tasks_are_scripted_by_their_own_scripts():
    assert {"mugs_move_across", "bottles_stand_on_mark"} <= set(scripted_tasks())
    assert SCRIPTS["mugs_move_across"] is mug_across
    assert SCRIPTS["bottles_stand_on_mark"] is bottle_on_mark


@pytest.mark.parametrize("task", sorted(SEEDS))
def test_the_script_reaches_stage_one_and_records_a_valid_episode(task, tmp_path):
    from spd_data import read_sim_episode, validate_episode
    from spd_vr._scripted import run_scripted_episode

    result = run_scripted_episode(task, SEEDS[task], tmp_path)
    assert result.max_score == 2
    assert result.stages_reached >= 1, result  # lifted in a hand
    validate_episode(result.path)
    ep = read_sim_episode(result.path)
    assert ep.task_sample["task"] == task and ep.n_ticks == result.n_ticks
    contact = np.asarray(ep.contact)
    assert contact.any() and not contact[0].any()
    assert not contact[-1].any(), "the operator let go at the end"


def first_moves(task: str, seed: int, ticks: int = 90) -> np.ndarray:
    """Both hands' wrist targets (2, 3) [m] after `ticks` ticks of `task`'s script from `seed` (no physics)."""
    from spd_sim import tasks
    from spd_vr._scripted.operator import Operator

    scene, _ = tasks.reset_task(task, seed=0)  # the same scene: only the operator's own draws differ
    op = Operator(scene, np.random.default_rng([seed, 7919]))
    gen = SCRIPTS[task](op)
    for _ in range(ticks):
        next(gen)
    return np.array([op.wrist_command(s)[0] for s in ("left", "right")])


@pytest.mark.parametrize("task", sorted(SEEDS))
def test_the_operator_varies_its_moves_with_the_seed(task):
    moves = [first_moves(task, seed) for seed in range(4)]
    spread = np.ptp(np.stack(moves), axis=0).max()
    assert spread > 0.005, f"the first 1.5 s of {task} are the same trajectory for every seed"


def test_the_mug_set_down_spot_lies_past_the_rubrics_midline_margin():
    from spd_sim import RUBRICS

    assert (
        AcrossPlan().spot_out_m[0] > RUBRICS["mug_across"].ACROSS_M + 0.03
    )  # room for the mug shifting on release
