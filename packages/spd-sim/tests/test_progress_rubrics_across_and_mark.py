"""The `mug_across` and `bottle_on_mark` rubrics (tasks `mugs_move_across`, `bottles_stand_on_mark`): states
built by placing objects (free-joint qpos) with hand contacts stubbed, each threshold checked just inside and
just outside, generated placements against the documented rule, and stage order (no goal before a lift)."""

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spd_sim import _progress_rubrics as rubrics
from spd_sim._assets import bottles
from spd_sim._errors import InvalidInputError
from spd_sim._progress_rubrics import LIFT_HEIGHT_M, ON_TABLE_Z_M, UPRIGHT_COS, make_rubric
from spd_sim._scene import Scene
from spd_sim._tasks import get, reset_task

UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])


def place(scene: Scene, body: str, pos: np.ndarray, quat: np.ndarray = UPRIGHT) -> None:
    scene.place_object(body, pos, quat)


def tilted_about_x(angle_rad: float) -> np.ndarray:
    return np.array([np.cos(angle_rad / 2), np.sin(angle_rad / 2), 0.0, 0.0])


def held_by(monkeypatch, side: str | None, body: str) -> None:
    """Stub the rubric's hand contacts: `side` touches `body` (None: no hand touches anything)."""
    contacts = {"left": set(), "right": set()}
    if side is not None:
        contacts[side] = {body}
    monkeypatch.setattr(rubrics, "hand_object_contacts", lambda scene: contacts)


def lift(scene: Scene, rubric, body: str, monkeypatch, side: str = "left") -> None:
    """Lift `body` just over the lift threshold in `side`'s hand and score it (stage 1)."""
    p = scene.data.xpos[scene.model.body(body).id].copy()
    place(scene, body, p + [0.0, 0.0, LIFT_HEIGHT_M + 0.005])
    held_by(monkeypatch, side, body)
    assert rubric.update(scene) == 1


@pytest.fixture(scope="module")
def mug_scene():
    scene, _ = reset_task("mugs_move_across", seed=0)
    return scene


@pytest.fixture(scope="module")
def bottle_scene():
    scene, _ = reset_task("bottles_stand_on_mark", seed=0)
    return scene


def fresh(scene: Scene, name: str):
    scene.reset()
    mujoco.mj_forward(scene.model, scene.data)
    return make_rubric(name, scene)


def test_the_new_tasks_name_their_rubrics_and_score_both_stages():
    assert get("mugs_move_across").rubric == "mug_across"
    assert get("bottles_stand_on_mark").rubric == "bottle_on_mark"
    assert get("bottles_stand_on_mark").options["mark"] is True
    assert rubrics.RUBRICS["mug_across"] is rubrics.MugAcross
    assert rubrics.RUBRICS["bottle_on_mark"] is rubrics.BottleOnMark


def test_mug_across_needs_a_lift_then_a_release_past_the_midline_on_the_other_side(mug_scene, monkeypatch):
    scene = mug_scene
    rubric = fresh(scene, "mug_across")
    assert rubric.max_score == 2 and rubric.stage_names() == ("lifted", "set down upright on the other side")
    y0 = float(scene.data.xpos[rubric.ids[0], 1])
    other = -1.0 if y0 >= 0 else 1.0
    across = rubrics.MugAcross.ACROSS_M
    held_by(monkeypatch, None, "mug_0")
    place(scene, "mug_0", np.array([0.33, other * (across + 0.01), 1e-4]))
    assert rubric.update(scene) == 0, "teleported across without a lift"
    place(scene, "mug_0", np.array([0.33, y0, 1e-4]))
    lift(scene, rubric, "mug_0", monkeypatch)
    for y, score in ((across + 0.002, 2), (across - 0.002, 1), (-(across + 0.01), 1)):
        place(scene, "mug_0", np.array([0.33, other * y, 1e-4]))
        held_by(monkeypatch, None, "mug_0")
        assert rubric.update(scene) == score, y
    place(scene, "mug_0", np.array([0.33, other * (across + 0.01), 1e-4]))
    held_by(monkeypatch, "right", "mug_0")
    assert rubric.update(scene) == 1, "still in a hand"
    held_by(monkeypatch, None, "mug_0")
    assert rubric.update(scene) == 2
    place(scene, "mug_0", np.array([0.33, other * (across + 0.01), ON_TABLE_Z_M + 0.002]))
    assert rubric.update(scene) == 1, "above the table, not on it"
    place(scene, "mug_0", np.array([0.33, other * (across + 0.01), ON_TABLE_Z_M - 0.002]))
    assert rubric.update(scene) == 2


def test_mug_across_counts_only_upright_mugs(mug_scene, monkeypatch):
    scene = mug_scene
    rubric = fresh(scene, "mug_across")
    other = -1.0 if scene.data.xpos[rubric.ids[0], 1] >= 0 else 1.0
    lift(scene, rubric, "mug_0", monkeypatch)
    held_by(monkeypatch, None, "mug_0")
    limit = float(np.arccos(UPRIGHT_COS))
    for angle, score in ((limit - 0.01, 2), (limit + 0.01, 1), (np.pi / 2, 1)):
        place(scene, "mug_0", np.array([0.33, other * 0.12, 1e-4]), tilted_about_x(angle))
        assert rubric.update(scene) == score, angle


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    y_m=st.floats(-0.3, 0.3),
    z_m=st.floats(0.0, 0.03),
    tilt_rad=st.floats(0.0, 0.6),
    held=st.sampled_from([None, "left", "right"]),
)
def test_mug_across_follows_its_rule_on_generated_placements(
    mug_scene, monkeypatch, y_m, z_m, tilt_rad, held
):
    scene = mug_scene
    rubric = fresh(scene, "mug_across")
    other = -1.0 if scene.data.xpos[rubric.ids[0], 1] >= 0 else 1.0
    lift(scene, rubric, "mug_0", monkeypatch)
    place(scene, "mug_0", np.array([0.33, y_m, z_m]), tilted_about_x(tilt_rad))
    held_by(monkeypatch, held, "mug_0")
    expected = (
        held is None
        and y_m * other > rubrics.MugAcross.ACROSS_M
        and z_m < ON_TABLE_Z_M
        and np.cos(tilt_rad) > UPRIGHT_COS
    )
    assert rubric.update(scene) == 1 + int(expected)


def test_bottle_on_mark_needs_a_lift_then_a_release_within_the_tolerance(bottle_scene, monkeypatch):
    scene = bottle_scene
    rubric = fresh(scene, "bottle_on_mark")
    assert rubric.max_score == 2 and rubric.stage_names() == ("lifted", "standing on the mark")
    mark = scene.data.xpos[scene.model.body(bottles.MARK_NAME).id, :2].copy()
    tol = rubrics.BottleOnMark.PLACE_TOL_M
    held_by(monkeypatch, None, "bottle_1")
    place(scene, "bottle_1", np.array([*mark, 1e-4]))
    assert rubric.update(scene) == 0, "teleported onto the mark without a lift"
    rubric = fresh(scene, "bottle_on_mark")
    lift(scene, rubric, "bottle_1", monkeypatch, side="right")
    held_by(monkeypatch, None, "bottle_1")
    for dx, score in ((tol - 0.002, 2), (tol + 0.002, 1), (0.0, 2)):
        place(scene, "bottle_1", np.array([mark[0] + dx, mark[1], 1e-4]))
        assert rubric.update(scene) == score, dx
    held_by(monkeypatch, "left", "bottle_1")
    assert rubric.update(scene) == 1, "still in a hand"
    held_by(monkeypatch, None, "bottle_1")
    limit = float(np.arccos(UPRIGHT_COS))
    for angle, score in ((limit - 0.01, 2), (limit + 0.01, 1)):
        place(scene, "bottle_1", np.array([*mark, 1e-4]), tilted_about_x(angle))
        assert rubric.update(scene) == score, angle
    # Another bottle that was never lifted, on the mark, scores no placement of its own.
    rubric = fresh(scene, "bottle_on_mark")
    lift(scene, rubric, "bottle_1", monkeypatch)
    held_by(monkeypatch, "left", "bottle_1")
    place(scene, "bottle_2", np.array([*mark, 1e-4]))
    assert rubric.update(scene) == 1


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    offset=st.tuples(st.floats(-0.06, 0.06), st.floats(-0.06, 0.06)),
    z_m=st.floats(0.0, 0.03),
    held=st.sampled_from([None, "left", "right"]),
)
def test_bottle_on_mark_follows_its_rule_on_generated_placements(
    bottle_scene, monkeypatch, offset, z_m, held
):
    scene = bottle_scene
    rubric = fresh(scene, "bottle_on_mark")
    mark = scene.data.xpos[scene.model.body(bottles.MARK_NAME).id, :2].copy()
    lift(scene, rubric, "bottle_0", monkeypatch)
    place(scene, "bottle_0", np.array([mark[0] + offset[0], mark[1] + offset[1], z_m]))
    held_by(monkeypatch, held, "bottle_0")
    expected = held is None and np.hypot(*offset) < rubrics.BottleOnMark.PLACE_TOL_M and z_m < ON_TABLE_Z_M
    assert rubric.update(scene) == 1 + int(expected)


def test_the_mark_is_a_visual_disc_in_a_cell_of_its_own():
    for seed in range(5):
        scene, _ = reset_task("bottles_stand_on_mark", seed=seed)
        disc = scene.model.geom(f"{bottles.MARK_NAME}_disc")
        assert disc.contype[0] == 0 and disc.conaffinity[0] == 0
        mark = scene.data.xpos[scene.model.body(bottles.MARK_NAME).id, :2]
        for o in scene.objects:
            if o.body.startswith("bottle_"):
                p = scene.data.xpos[scene.model.body(o.body).id, :2]
                assert np.linalg.norm(p - mark) > 0.09, (seed, o.body)  # a 10 cm cell apart


def test_bottle_on_mark_on_a_scene_without_a_mark_names_the_option():
    scene, _ = reset_task("bottles_toss_in_bin", seed=0)
    with pytest.raises(InvalidInputError, match="mark=True"):
        make_rubric("bottle_on_mark", scene)
