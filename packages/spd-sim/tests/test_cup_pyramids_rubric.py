"""The two-small-pyramids rubric (`cup_pyramids_of_three`, task cups_stack_two_threes): states built by placing
cups, scored stage by stage; a middle cup needs two bottom cups of its own."""

import numpy as np
import pytest

from spd_sim._assets import cups
from spd_sim._progress_rubrics import make_rubric
from spd_sim._sampling import Sampler
from spd_sim._tasks import get, reset_task


def place(scene, body: str, pos: np.ndarray, quat: np.ndarray = cups.INVERTED_QUAT) -> None:
    scene.place_object(body, pos, quat)


@pytest.fixture
def scene_params():
    scene, sample = reset_task("cups_stack_two_threes", seed=2)
    return scene, cups.sample_cup_set(Sampler(values=sample.values), "cups")


def test_the_task_is_scored_by_the_two_pyramids_rubric_with_eight_points(scene_params):
    scene, _ = scene_params
    assert get("cups_stack_two_threes").rubric == "cup_pyramids_of_three"
    rubric = make_rubric("cup_pyramids_of_three", scene)
    assert rubric.max_score == 8 and rubric.nests == [[0, 1, 2], [3, 4, 5]]
    assert rubric.update(scene) == 0  # two nests: both bottom cups covered
    assert rubric.stage_names()[-1] == "8 of 8 (two pyramids, nests apart)"


def test_two_small_pyramids_score_eight_in_order(scene_params):
    scene, params = scene_params
    rubric = make_rubric("cup_pyramids_of_three", scene)
    # Each nest's bottom cup stays; its top cup goes beside it (one pyramid pitch along x), its middle cup
    # onto the two (as the scripted operator builds them).
    pitch, up = np.diff(cups.pyramid_positions_m(params, np.zeros(2), 0.0, rows=(2, 1)), axis=0)[:2]
    steps = []
    for bottom, middle, top in (("cup_0", "cup_1", "cup_2"), ("cup_3", "cup_4", "cup_5")):
        b = scene.data.xpos[scene.model.body(bottom).id].copy()
        steps += [(top, b + pitch), (middle, b + 0.5 * pitch + [0.0, 0.0, up[2]])]
    # cup_2 beside: 1 bottom (cup_0 still covered); cup_1 onto the pair: nest apart, 2 bottoms, 1 middle.
    for (name, pos), score in zip(steps, (1, 4, 5, 8), strict=True):
        place(scene, name, pos)
        assert rubric.update(scene) == score, name
    assert rubric.placement(scene) == (4, 2, 0)


def test_two_middle_cups_on_a_shared_support_count_once(scene_params):
    scene, params = scene_params
    row = cups.pyramid_positions_m(params, np.array([0.40, 0.0]), np.pi / 2, rows=(4, 3))
    # Bottom row of four (cups 0, 1, 2, 3), middles over gaps 0-1 and 1-2 (sharing cup 1): one counts.
    for name, pos in zip(
        ("cup_0", "cup_1", "cup_2", "cup_3", "cup_4", "cup_5"), row[:4] + row[4:6], strict=True
    ):
        place(scene, name, pos)
    shared = make_rubric("cup_pyramids_of_three", scene).placement(scene)
    assert shared == (4, 1, 0)
    assert make_rubric("cup_stacking", scene).placement(scene) == (3, 2, 0)  # the big pyramid counts both
    place(scene, "cup_5", row[6])  # over gap 2-3 instead: disjoint supports, both count
    assert make_rubric("cup_pyramids_of_three", scene).placement(scene) == (4, 2, 0)
