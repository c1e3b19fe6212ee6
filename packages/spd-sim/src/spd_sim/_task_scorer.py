"""Scoring an episode of a task: its progress rubric plus the task's success stage.

    scorer = task_scorer("jenga_tower_extract", scene)   # right after reset (the rubric records it)
    for tick in episode:
        scene.step(command)
        scorer.update(scene)                             # once per 60 Hz control tick
    scorer.score, scorer.best, scorer.success, scorer.reached_success, scorer.stages

The success stage is the task's `Task.success_score` (default: the rubric's maximum). `success` asks it of
the score now (a scripted attempt is kept when it ends in success); `reached_success` of the best score so
far, so a stage reached and lost again still counts (the evaluation figure's "fraction of trials reaching
each stage").
"""

from __future__ import annotations

import dataclasses

from spd_sim import _tasks as tasks
from spd_sim._errors import UnknownNameError
from spd_sim._progress_rubrics import Rubric, make_rubric
from spd_sim._scene import Scene


@dataclasses.dataclass
class TaskScorer:
    """A task's rubric with its stage names and success score; `best` is the highest score so far."""

    task: str
    rubric: Rubric
    success_score: int
    best: int = 0

    def update(self, scene: Scene) -> int:
        score = int(self.rubric.update(scene))
        self.best = max(self.best, score)
        return score

    @property
    def rubric_name(self) -> str:
        return self.rubric.name

    @property
    def stages(self) -> tuple[str, ...]:
        """Stage names 1..max_score."""
        return self.rubric.stage_names()

    @property
    def score(self) -> int:
        return int(self.rubric.score)

    @property
    def max_score(self) -> int:
        return int(self.rubric.max_score)

    @property
    def success(self) -> bool:
        """The score now is at least the success score."""
        return self.score >= self.success_score

    @property
    def reached_success(self) -> bool:
        """The best score so far is at least the success score."""
        return self.best >= self.success_score


def scorable_tasks() -> list[str]:
    """Tasks that have a progress rubric."""
    return [t for t in tasks.list_tasks() if tasks.get(t).rubric]


def task_scorer(task: str, scene: Scene) -> TaskScorer:
    """The scorer of `task` for `scene` at its initial state.

    Raises `UnknownNameError` (listing the scorable tasks) for a task without a progress rubric.
    """
    spec = tasks.get(task)
    if spec.rubric is None:
        raise UnknownNameError("scorable task", task, scorable_tasks())
    rubric = make_rubric(spec.rubric, scene)
    goal = spec.success_score if spec.success_score is not None else rubric.max_score
    return TaskScorer(task, rubric, int(goal))
