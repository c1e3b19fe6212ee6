"""The brick relay (`jenga_slide_across`) and vowel/consonant sort (`spelling_blocks_sort_vowels_consonants`)
rubrics: states built by placing objects (free-joint qpos) with the hand contacts given, scores checked stage by
stage, just above and below each documented threshold, and against a reference over generated placements."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spd_sim import _progress_rubrics as rubrics
from spd_sim._assets import blocks
from spd_sim._progress_rubrics import BrickRelay, VowelConsonantSort, make_rubric
from spd_sim._scene import Scene
from spd_sim._task_scorer import task_scorer
from spd_sim._tasks import get, reset_task

RELAY_TASK = "jenga_slide_across"
SORT_TASK = "spelling_blocks_sort_vowels_consonants"


def move_to(scene: Scene, body: str, xy_m: np.ndarray) -> None:
    """Teleport free body `body` to world `xy_m` at its height, at rest, and recompute positions."""
    z = scene.data.xpos[scene.model.body(body).id][2]
    scene.place_object(body, [*xy_m, z])


def touching(monkeypatch, left: set[str] = frozenset(), right: set[str] = frozenset()) -> None:
    """Which objects each hand touches from now on (the contact query is tested in test_contacts)."""
    monkeypatch.setattr(rubrics, "hand_object_contacts", lambda s: {"left": set(left), "right": set(right)})


def test_the_new_tasks_are_scored_by_their_rubrics_with_their_success_stages():
    assert get(RELAY_TASK).rubric == "brick_relay" and get(RELAY_TASK).success_score is None
    assert get(SORT_TASK).rubric == "sort_vowels_consonants" and get(SORT_TASK).success_score == 1
    scene, _ = reset_task(RELAY_TASK, seed=0)
    scorer = task_scorer(RELAY_TASK, scene)
    assert scorer.max_score == scorer.success_score == 3
    assert scorer.stages == (
        "given (pushed towards the other hand)",
        "taken over by the other hand",
        "delivered",
    )
    scene, _ = reset_task(SORT_TASK, seed=0)
    scorer = task_scorer(SORT_TASK, scene)
    assert (scorer.max_score, scorer.success_score) == (2, 1)
    assert scorer.stages == ("vowels left", "all sorted")


def relay_scene() -> tuple[Scene, BrickRelay, str, float]:
    """A relay scene, its rubric, a brick on the left (+y, the left hand gives) and its start y."""
    scene, _ = reset_task(RELAY_TASK, seed=0)
    rubric = make_rubric("brick_relay", scene)
    y = {b: float(scene.data.xipos[scene.model.body(b).id, 1]) for b in rubric.bricks}
    brick = max(y, key=y.get)
    assert y[brick] > 0.0
    return scene, rubric, brick, y[brick]


def test_relay_scores_give_takeover_and_delivery_in_order(monkeypatch):
    scene, rubric, brick, y0 = relay_scene()
    x0 = float(scene.data.xipos[scene.model.body(brick).id, 0])
    touching(monkeypatch)
    # Teleported across the table without a hand: nothing (the give must happen under the giver's hand).
    move_to(scene, brick, np.array([x0, -0.15]))
    assert rubric.update(scene) == 0
    # The taker pushing it first does not give it either.
    touching(monkeypatch, right={brick})
    assert rubric.update(scene) == 0
    move_to(scene, brick, np.array([x0, y0]))
    touching(monkeypatch)
    assert rubric.update(scene) == 0
    # The giver (left) pushes it towards the right: given (latched).
    touching(monkeypatch, left={brick})
    move_to(scene, brick, np.array([x0, y0 - 0.05]))
    assert rubric.update(scene) == 1
    # Both hands on it: not yet taken over; the taker alone: taken over (latched).
    touching(monkeypatch, left={brick}, right={brick})
    assert rubric.update(scene) == 1
    touching(monkeypatch, right={brick})
    move_to(scene, brick, np.array([x0, -0.15]))
    assert rubric.update(scene) == 2, "held, not delivered"
    touching(monkeypatch)
    assert rubric.update(scene) == 3
    move_to(scene, brick, np.array([x0, 0.05]))
    assert rubric.update(scene) == 2, "delivery is an end state; give and take-over are latched"


@pytest.mark.parametrize(("factor", "given"), [(0.9, False), (1.1, True)])
def test_relay_gives_just_past_the_give_distance(monkeypatch, factor, given):
    scene, rubric, brick, y0 = relay_scene()
    x0 = float(scene.data.xipos[scene.model.body(brick).id, 0])
    touching(monkeypatch, left={brick})
    move_to(scene, brick, np.array([x0, y0 - factor * BrickRelay.GIVE_M]))
    assert rubric.update(scene) == int(given)


@pytest.mark.parametrize(("factor", "delivered"), [(0.9, False), (1.1, True)])
def test_relay_delivers_just_past_the_delivery_line(monkeypatch, factor, delivered):
    scene, rubric, brick, y0 = relay_scene()
    x0 = float(scene.data.xipos[scene.model.body(brick).id, 0])
    touching(monkeypatch, left={brick})
    move_to(scene, brick, np.array([x0, y0 - 0.05]))
    rubric.update(scene)
    touching(monkeypatch, right={brick})
    rubric.update(scene)
    touching(monkeypatch)
    move_to(scene, brick, np.array([x0, -factor * BrickRelay.DELIVER_M]))
    assert rubric.update(scene) == 2 + int(delivered)


def test_relay_takes_the_best_brick_and_each_brick_has_its_own_giver(monkeypatch):
    scene, rubric, brick, y0 = relay_scene()
    x0 = float(scene.data.xipos[scene.model.body(brick).id, 0])
    # The right hand moving a left brick towards the right does not give it (it is not the giver).
    touching(monkeypatch, right={brick})
    move_to(scene, brick, np.array([x0, y0 - 0.05]))
    assert rubric.update(scene) == 0
    for k in range(len(rubric.bricks)):
        assert rubric.giver[k] == ("left" if rubric.toward[k] < 0 else "right")
        assert rubric.taker[k] != rubric.giver[k]


SORT_SCENE: dict[str, object] = {}


def sort_scene() -> tuple[Scene, list[str], np.ndarray]:
    """The sort task's scene (built once), its blocks and which are vowels (from their letters)."""
    if not SORT_SCENE:
        scene, _ = reset_task(SORT_TASK, seed=3)
        kinds = {o.body: o.kind for o in scene.objects}
        names = [o.body for o in scene.objects if o.body.startswith("block_")]
        SORT_SCENE.update(
            scene=scene, names=names, vowel=np.array([kinds[b][-1] in blocks.VOWELS for b in names])
        )
    return SORT_SCENE["scene"], SORT_SCENE["names"], SORT_SCENE["vowel"]


def place_row(scene: Scene, names: list[str], y_m: list[float]) -> None:
    """Blocks at x 0.25, 0.30, ... (apart) and the given world y."""
    for k, (b, y) in enumerate(zip(names, y_m, strict=True)):
        move_to(scene, b, np.array([0.25 + 0.05 * k, y]))


@settings(max_examples=40, deadline=None)
@given(
    y=st.lists(st.floats(-0.25, 0.25), min_size=8, max_size=8),
    held=st.sets(st.integers(0, 7), max_size=2),
    touched_before=st.booleans(),
)
def test_sort_score_matches_the_sides_of_the_released_blocks(y, held, touched_before):
    scene, names, vowel = sort_scene()
    place_row(scene, names, [0.0] * len(names))
    rubric = VowelConsonantSort(scene)
    assert rubric.vowel.tolist() == vowel.tolist() and 0 < vowel.sum() < len(names)
    saved = rubrics.hand_object_contacts
    try:
        if touched_before:
            rubrics.hand_object_contacts = lambda s: {"left": {names[0]}, "right": set()}
            rubric.update(scene)
        held_names = {names[k] for k in held}
        rubrics.hand_object_contacts = lambda s: {"left": held_names, "right": set()}
        place_row(scene, names, y)
        score = rubric.update(scene)
    finally:
        rubrics.hand_object_contacts = saved
    sign = np.where(vowel, 1.0, -1.0)
    ok = (np.array(y) * sign > VowelConsonantSort.SIDE_MARGIN_M) & np.array(
        [k not in held for k in range(len(names))]
    )
    touched = touched_before or bool(held)
    vowels_left = touched and ok[vowel].all()
    assert score == int(vowels_left) + int(vowels_left and ok.all())


def test_sort_scores_nothing_for_a_sorted_table_no_hand_touched(monkeypatch):
    scene, names, vowel = sort_scene()
    sorted_y = [0.1 if v else -0.1 for v in vowel]
    place_row(scene, names, sorted_y)
    rubric = VowelConsonantSort(scene)
    touching(monkeypatch)
    assert rubric.update(scene) == 0
    touching(monkeypatch, right={names[0]})
    assert rubric.update(scene) == (0 if vowel[0] else 1), "a held block is not on its side"
    touching(monkeypatch)
    assert rubric.update(scene) == 2, "touched once (latched), now released and all sorted"


@pytest.mark.parametrize(("factor", "on_side"), [(0.9, False), (1.1, True)])
def test_a_block_is_on_its_side_just_past_the_margin(monkeypatch, factor, on_side):
    scene, names, vowel = sort_scene()
    margin = VowelConsonantSort.SIDE_MARGIN_M
    sorted_y = [0.1 if v else -0.1 for v in vowel]
    consonant = int(np.flatnonzero(~vowel)[0])
    vowel_k = int(np.flatnonzero(vowel)[0])
    touching(monkeypatch, left={names[0]})
    place_row(scene, names, sorted_y)
    rubric = VowelConsonantSort(scene)
    rubric.update(scene)
    touching(monkeypatch)
    y = list(sorted_y)
    y[consonant] = -factor * margin
    place_row(scene, names, y)
    assert rubric.update(scene) == 1 + int(on_side)
    y[vowel_k] = factor * margin
    place_row(scene, names, y)
    assert rubric.update(scene) == 2 * int(on_side)
