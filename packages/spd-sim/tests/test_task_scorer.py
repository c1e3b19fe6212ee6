"""Task scoring: a task's progress rubric plus its success stage (`Task.success_score`)."""

import pytest

from spd_sim._errors import SpdSimError, UnknownNameError
from spd_sim._task_scorer import scorable_tasks, task_scorer
from spd_sim._tasks import reset_task


def test_task_scorer_success_is_the_tasks_success_stage_and_names_scorable_tasks():
    scene, _ = reset_task("jenga_tower_extract", seed=0)
    scorer = task_scorer("jenga_tower_extract", scene)
    assert scorer.success_score == 1 and scorer.max_score == 3
    assert scorer.stages == ("pushed out", "pulled free", "on top")
    assert scorer.update(scene) == 0 and not scorer.success and not scorer.reached_success
    scorer.best = 1  # reached once, lost again: reached_success stays, success follows the score now
    assert scorer.reached_success and not scorer.success
    assert "spelling_blocks_spelling" in scorable_tasks()
    scene, _ = reset_task("jenga_handover_r2l", seed=0)
    with pytest.raises(UnknownNameError, match=r"valid scorable tasks: .*jenga_tower_extract"):
        task_scorer("jenga_handover_r2l", scene)


def test_a_task_without_a_rubric_or_an_unknown_task_raises_the_packages_error_naming_the_valid_ones():
    scene, _ = reset_task("jenga_handover_r2l", seed=0)
    with pytest.raises(SpdSimError) as no_rubric:
        task_scorer("jenga_handover_r2l", scene)
    assert isinstance(no_rubric.value, LookupError)  # callers that caught LookupError still do
    assert set(no_rubric.value.valid) == set(scorable_tasks())
    with pytest.raises(UnknownNameError, match=r"valid tasks: .*jenga_tower_extract"):
        task_scorer("no_such_task", scene)
