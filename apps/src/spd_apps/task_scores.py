"""Scoring a sim episode: the task's progress rubric (spd_sim.rubrics) where it has one, plus a success rule.

`make_scorer(task, scene)` returns a `TaskScorer` with the rubric's ordered stages, `update(scene) -> score`
once per control tick, and `success` = the score reached the task's success stage (`SUCCESS_SCORE`, by
default the rubric's maximum). Tasks without a rubric in spd-sim get the small scorers below (they belong in
`spd_sim.rubrics`):

* spelling_blocks_spelling (`SpellingFirstLetter`): the first step of spelling the word: 1 the word's first
  letter block moved 3 cm towards the mark while a hand touches it (latched), 2 it rests released within
  4 cm of the mark where the word starts (`MARK_XY_M`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

STAGES: dict[str, tuple[str, ...]] = {
    "jenga": ("pushed out", "pulled free", "on top"),
    "bottles_in_bin": ("1 bottle in bin", "2 bottles", "3 bottles", "4 bottles"),
    "mug_hanging": ("lifted", "handed over", "hung"),
    "plate_racking": tuple(f"stage {i}" for i in range(1, 9)),
    "cup_stacking": tuple(f"stage {i}" for i in range(1, 9)),
    "spelling_first_letter": ("first letter moved", "first letter on the mark"),
}
"""Stage names per rubric, in order (stage i is reached when the score is >= i)."""

SUCCESS_SCORE: dict[str, int] = {
    "jenga_tower_extract": 1,  # the scripted operator's task: push a middle block out, tower standing
    "bottles_toss_in_bin": 1,  # one bottle tossed into the bin
}
"""Score that counts as success when it is not the rubric's maximum."""

PLACE_TARGET_TOL_M = 0.04


class SpellingFirstLetter:
    """The first step of spelling the word: slide its first letter onto the mark where the word starts; max 2.

    1. moved (latched): the block came 3 cm closer to the mark while a hand touched it;
    2. placed (now, after 1): its centre within `PLACE_TARGET_TOL_M` of the mark, released (a cube rests on
       any face).
    The mark is `MARK_XY_M`, in front of the robot between the hands.
    """

    name = "spelling_first_letter"
    max_score = 2
    MARK_XY_M = np.array([0.34, 0.0])

    def __init__(self, scene):
        import mujoco

        word = scene.sample.values.get("spelling/word") if scene.sample is not None else None
        if word is None:
            raise ValueError("the spelling scorer needs a task that draws a word (spelling_blocks_spelling)")
        self.word = str(word)
        first = next(o for o in scene.objects if o.kind == f"block_{self.word[0]}")
        self.body = first.body
        self.id = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_BODY, first.body)
        self.start_dist_m = float(np.linalg.norm(scene.data.xipos[self.id, :2] - self.MARK_XY_M))
        self.moved = False
        self.score = 0

    def update(self, scene) -> int:
        from spd_sim.contacts import hand_object_contacts

        held = set().union(*hand_object_contacts(scene).values())
        p = scene.data.xipos[self.id]
        dist = float(np.linalg.norm(p[:2] - self.MARK_XY_M))
        if not self.moved and self.body in held and dist < self.start_dist_m - 0.03:
            self.moved = True
        placed = self.moved and self.body not in held and dist < PLACE_TARGET_TOL_M
        self.score = int(self.moved) + int(placed)
        return self.score


EXTRA_RUBRICS = {"spelling_blocks_spelling": SpellingFirstLetter}


@dataclasses.dataclass
class TaskScorer:
    task: str
    rubric_name: str
    stages: tuple[str, ...]
    success_score: int
    rubric: object = None

    def reset(self, scene) -> None:
        """Record the initial state (call right before the episode starts)."""
        from spd_sim.rubrics import make_rubric

        if self.task in EXTRA_RUBRICS:
            self.rubric = EXTRA_RUBRICS[self.task](scene)
        else:
            self.rubric = make_rubric(self.rubric_name, scene)

    def update(self, scene) -> int:
        return int(self.rubric.update(scene))

    @property
    def score(self) -> int:
        return int(self.rubric.score)

    @property
    def max_score(self) -> int:
        return int(self.rubric.max_score)

    @property
    def success(self) -> bool:
        return self.score >= self.success_score


def make_scorer(task: str, scene) -> TaskScorer:
    """The scorer of `task`; raises LookupError naming the scorable tasks when it has none."""
    if task in EXTRA_RUBRICS:
        cls = EXTRA_RUBRICS[task]
        scorer = TaskScorer(task, cls.name, STAGES[cls.name], cls.max_score)
    else:
        rubric = scene.task.rubric if scene.task is not None else None
        if rubric is None:
            from spd_sim import tasks

            scorable = [t for t in tasks.list_tasks() if tasks.get(t).rubric] + list(EXTRA_RUBRICS)
            raise LookupError(f"task {task!r} has no progress rubric; scorable tasks: {', '.join(scorable)}")
        from spd_sim.rubrics import RUBRICS

        scorer = TaskScorer(task, rubric, STAGES.get(rubric, ()), 0)
        scorer.success_score = SUCCESS_SCORE.get(task, RUBRICS[rubric].max_score or 1)
    scorer.reset(scene)
    if not scorer.stages:
        scorer.stages = tuple(f"stage {i}" for i in range(1, scorer.max_score + 1))
    if task not in SUCCESS_SCORE and task not in EXTRA_RUBRICS:
        scorer.success_score = scorer.max_score
    return scorer
