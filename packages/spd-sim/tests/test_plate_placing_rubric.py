"""The plate placing rubric of `dishes_plate_dishes`: out of the rack, then flat on the table, one per side."""

from __future__ import annotations

import numpy as np
import pytest

from spd_sim import _progress_rubrics as rubrics
from spd_sim._progress_rubrics import LIFT_HEIGHT_M, PLATE_FLAT_COS, PLATE_ON_TABLE_Z_M, make_rubric
from spd_sim._tasks import get, reset_task

FLAT_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


def place(scene, body: str, pos, quat=None) -> None:
    scene.place_object(body, pos, quat)


def tilted_quat(cos_normal_z: float) -> np.ndarray:
    """A rotation about world x whose body z axis has world z component `cos_normal_z`."""
    half = np.arccos(cos_normal_z) / 2
    return np.array([np.cos(half), np.sin(half), 0.0, 0.0])


def com_z(scene, body: str) -> float:
    return float(scene.data.xipos[scene.model.body(body).id, 2])


@pytest.fixture
def racked():
    scene, _ = reset_task("dishes_plate_dishes", seed=0)
    return scene, make_rubric("plate_placing", scene)


def test_the_task_is_scored_by_it():
    assert get("dishes_plate_dishes").rubric == "plate_placing"


def test_out_of_the_rack_then_flat_in_front_of_each_hand_scores_two_per_plate(racked):
    scene, rubric = racked
    assert rubric.update(scene) == 0 and rubric.max_score == 4
    p0 = scene.data.xpos[scene.model.body("plate_0").id].copy()
    place(scene, "plate_0", p0 + [0.0, 0.0, 0.2])
    assert rubric.update(scene) == 1  # lifted out
    place(scene, "plate_0", [0.30, 0.18, 1e-4], FLAT_QUAT)
    assert rubric.update(scene) == 2  # laid in front of the left hand
    place(scene, "plate_1", [0.30, -0.18, 1e-4], FLAT_QUAT)
    assert rubric.update(scene) == 2  # teleported: never lifted, so not laid either
    place(scene, "plate_1", [0.30, -0.18, 0.3])
    rubric.update(scene)
    place(scene, "plate_1", [0.30, -0.18, 1e-4], FLAT_QUAT)
    assert rubric.update(scene) == 4
    place(scene, "plate_1", [0.30, 0.40, 1e-4], FLAT_QUAT)
    assert rubric.update(scene) == 3  # both on the left: one laid point for that side


def test_the_lift_threshold(racked):
    scene, rubric = racked
    p0 = scene.data.xpos[scene.model.body("plate_0").id].copy()
    z0 = rubric.start_z_m[0]
    place(scene, "plate_0", p0 + [0.0, 0.0, LIFT_HEIGHT_M - 0.002])
    assert com_z(scene, "plate_0") < z0 + LIFT_HEIGHT_M and rubric.update(scene) == 0
    place(scene, "plate_0", p0 + [0.0, 0.0, LIFT_HEIGHT_M + 0.002])
    assert rubric.update(scene) == 1


@pytest.mark.parametrize(("cos_z", "laid"), [(PLATE_FLAT_COS + 0.02, True), (PLATE_FLAT_COS - 0.02, False)])
def test_flat_means_the_normal_near_vertical(racked, cos_z, laid):
    scene, rubric = racked
    rubric.lifted[:] = True
    place(scene, "plate_0", [0.30, 0.18, 0.01], tilted_quat(cos_z))
    assert bool(rubric.laid(scene)[0]) is laid
    place(scene, "plate_0", [0.30, 0.18, 0.01], tilted_quat(-cos_z))  # upside down counts the same
    assert bool(rubric.laid(scene)[0]) is laid


def test_on_the_table_means_low(racked):
    scene, rubric = racked
    place(scene, "plate_0", [0.30, 0.18, 0.0], FLAT_QUAT)
    offset = com_z(scene, "plate_0")  # centre of mass above the underside, lying flat
    place(scene, "plate_0", [0.30, 0.18, PLATE_ON_TABLE_Z_M - offset - 0.002], FLAT_QUAT)
    assert rubric.laid(scene)[0]
    place(scene, "plate_0", [0.30, 0.18, PLATE_ON_TABLE_Z_M - offset + 0.002], FLAT_QUAT)
    assert not rubric.laid(scene)[0]


def test_flat_on_the_rack_or_held_is_not_laid(racked, monkeypatch):
    scene, rubric = racked
    rack = scene.data.xpos[scene.model.body("dish_rack").id]
    place(scene, "plate_0", [rack[0], rack[1], 0.005], FLAT_QUAT)
    assert not rubric.laid(scene)[0]
    place(scene, "plate_0", [0.30, 0.18, 1e-4], FLAT_QUAT)
    monkeypatch.setattr(rubrics, "hand_object_contacts", lambda s: {"left": {"plate_0"}, "right": set()})
    assert not rubric.laid(scene)[0]
