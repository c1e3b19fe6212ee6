"""Task registry: every task builds, resets from a seed, steps, and `reconstruct(sample)` rebuilds it bitwise,
in this process and in another one; samples that do not match the registry fail naming the valid choices."""

import dataclasses
import hashlib
import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from spd_sim._assets import blocks
from spd_sim._errors import InvalidTaskSample, UnknownNameError
from spd_sim._progress_rubrics import RUBRICS, make_rubric
from spd_sim._robot import home_qpos
from spd_sim._sampling import SAMPLE_SCHEMA_VERSION, TaskSample
from spd_sim._scenes.spelling_blocks import WORDS
from spd_sim._tasks import get, list_tasks, reconstruct, reset_task

DATASET_TASKS = {
    "bottles": ["bottles_stand_on_mark", "bottles_toss_in_bin"],
    "cups": ["cups_pyramid", "cups_stack_two_threes", "cups_unstack"],
    "dishes": ["dishes_plate_dishes", "dishes_rack_dishes"],
    "jenga": [
        "jenga_criss_cross",
        "jenga_dominos",
        "jenga_handover_l2r",
        "jenga_handover_r2l",
        "jenga_hollow_tower",
        "jenga_slide_across",
        "jenga_tower",
        "jenga_tower_extract",
    ],
    "mugs": ["mugs_hang_mug", "mugs_move_across"],
    "spelling_blocks": [
        "spelling_blocks_pyramid",
        "spelling_blocks_sort_and_unload",
        "spelling_blocks_sort_vowels_consonants",
        "spelling_blocks_spelling",
    ],
}
ALL_TASKS = sorted(t for tasks in DATASET_TASKS.values() for t in tasks)
EVALUATION_RUBRICS = {
    "bottles_stand_on_mark": "bottle_on_mark",
    "bottles_toss_in_bin": "bottles_in_bin",
    "cups_pyramid": "cup_stacking",
    "cups_stack_two_threes": "cup_pyramids_of_three",
    "dishes_plate_dishes": "plate_placing",
    "dishes_rack_dishes": "plate_racking",
    "jenga_slide_across": "brick_relay",
    "jenga_tower_extract": "jenga",
    "mugs_hang_mug": "mug_hanging",
    "mugs_move_across": "mug_across",
    "spelling_blocks_sort_vowels_consonants": "sort_vowels_consonants",
    "spelling_blocks_spelling": "spelling_first_letter",  # scores the first step (the scripted operator's)
}
MODEL_FIELDS = (
    "body_mass",
    "body_inertia",
    "body_pos",
    "body_quat",
    "body_ipos",
    "geom_type",
    "geom_size",
    "geom_pos",
    "geom_quat",
    "geom_friction",
    "geom_rgba",
    "geom_contype",
    "geom_conaffinity",
    "geom_condim",
    "jnt_qposadr",
    "qpos0",
    "tex_data",
    "mat_rgba",
    "dof_armature",
    "actuator_gainprm",
)
"""Compiled model arrays that a reset randomizes or that must match for a replay to be the same scene."""


def model_digest(model: mujoco.MjModel, qpos: np.ndarray) -> str:
    h = hashlib.sha256()
    for field in MODEL_FIELDS:
        h.update(field.encode())
        h.update(np.ascontiguousarray(getattr(model, field)).tobytes())
    h.update(np.ascontiguousarray(qpos).tobytes())
    return h.hexdigest()


def assert_same_scene(a, b) -> None:
    for field in MODEL_FIELDS:
        x, y = getattr(a.model, field), getattr(b.model, field)
        assert x.shape == y.shape and x.tobytes() == y.tobytes(), field
    assert a.data.qpos.tobytes() == b.data.qpos.tobytes()
    assert a.initial_state.tobytes() == b.initial_state.tobytes()
    assert [o.body for o in a.objects] == [o.body for o in b.objects]


def test_registry_lists_the_dataset_tasks_by_scene():
    assert list_tasks() == ALL_TASKS
    for scene, tasks in DATASET_TASKS.items():
        assert list_tasks(scene) == tasks


def test_every_task_has_a_prompt_a_duration_and_its_rubric():
    for name in ALL_TASKS:
        task = get(name)
        assert task.target_duration_s > 0
        assert task.rubric == EVALUATION_RUBRICS.get(name)
        assert task.rubric is None or task.rubric in RUBRICS


@pytest.mark.parametrize("name", ALL_TASKS)
def test_task_resets_reconstructs_bitwise_and_steps(name):
    scene, sample = reset_task(name, seed=11)
    assert scene.prompt and len(scene.prompt) > 20
    again = reconstruct(TaskSample.from_json(sample.to_json()))
    assert_same_scene(scene, again)
    assert again.prompt == scene.prompt
    rubric = make_rubric(scene.task.rubric, scene) if scene.task.rubric else None
    command = home_qpos()
    for _ in range(30):  # 0.5 s, same commands on both
        scene.step(command)
        again.step(command)
        if rubric:
            rubric.update(scene)
    assert scene.data.qpos.tobytes() == again.data.qpos.tobytes()  # deterministic continuation
    assert np.all(np.isfinite(scene.data.qpos))
    free = [i for i, o in enumerate(scene.objects) if o.free]
    pos = scene.object_positions()[free]
    assert np.all(pos[:, 2] > -0.02) and np.all(np.abs(pos[:, :2] - [0.4, 0.0]) < 0.5), "an object fell off"
    dofs = [scene.model.jnt_dofadr[scene.model.body_jntadr[scene.object_body_ids[i]]] for i in free]
    speed = np.array([np.linalg.norm(scene.data.qvel[d : d + 3]) for d in dofs])
    assert speed.max() < 0.5, f"objects still moving at {speed.max():.2f} m/s with the robot at home"
    if rubric:
        assert rubric.score == 0, "nothing was done yet"


def test_resets_of_different_seeds_differ_in_assets_placement_and_physics():
    for name in (
        "bottles_toss_in_bin",
        "mugs_hang_mug",
        "cups_pyramid",
        "dishes_rack_dishes",
        "spelling_blocks_spelling",
    ):
        a, sa = reset_task(name, seed=0)
        b, sb = reset_task(name, seed=1)
        assert sa.values != sb.values
        assert not np.array_equal(a.model.body_mass, b.model.body_mass), name
        if a.model.ngeom == b.model.ngeom:
            assert not np.array_equal(a.model.geom_friction, b.model.geom_friction), name
        assert not np.array_equal(a.object_positions(), b.object_positions()), name


def test_spelling_prompt_names_the_word_and_its_blocks_are_on_the_table():
    words = set()
    for seed in range(6):
        scene, sample = reset_task("spelling_blocks_spelling", seed=seed)
        word = sample.values["spelling/word"]
        words.add(word)
        assert word in WORDS and word in scene.prompt
        letters = [o.kind.removeprefix("block_") for o in scene.objects]
        assert letters[: len(word)] == list(word)
    assert len(words) > 1


def test_sort_tasks_get_both_vowels_and_consonants():
    for name in ("spelling_blocks_sort_vowels_consonants", "spelling_blocks_sort_and_unload"):
        scene, _ = reset_task(name, seed=3)
        letters = [o.kind.removeprefix("block_") for o in scene.objects if o.kind.startswith("block_")]
        vowels = [c for c in letters if blocks.is_vowel(c)]
        assert len(vowels) == 3 and len(letters) - len(vowels) == 5


_CHILD = """
import hashlib, json, sys
import numpy as np
from spd_sim._tasks import reset_task
fields = {fields!r}
for name in {names!r}:
    scene, sample = reset_task(name, seed=5)
    h = hashlib.sha256()
    for f in fields:
        h.update(f.encode())
        h.update(np.ascontiguousarray(getattr(scene.model, f)).tobytes())
    h.update(np.ascontiguousarray(scene.data.qpos).tobytes())
    print(json.dumps({{"sample": sample.to_json(), "digest": h.hexdigest()}}))
"""


def test_reconstruction_is_bitwise_identical_across_processes():
    names = ["cups_pyramid", "mugs_hang_mug", "spelling_blocks_spelling", "bottles_toss_in_bin"]
    out = subprocess.run(
        [sys.executable, "-c", _CHILD.format(fields=MODEL_FIELDS, names=names)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    lines = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    assert len(lines) == len(names)
    for name, line in zip(names, lines, strict=True):
        scene, sample = reset_task(name, seed=5)
        assert sample.to_json() == line["sample"]  # same draws in both processes
        assert model_digest(scene.model, scene.data.qpos) == line["digest"]
        rebuilt = reconstruct(line["sample"])
        assert model_digest(rebuilt.model, rebuilt.data.qpos) == line["digest"]


def test_unknown_task_names_the_valid_tasks():
    with pytest.raises(UnknownNameError, match="valid tasks: bottles_stand_on_mark, bottles_toss_in_bin"):
        get("cups_juggle")
    with pytest.raises(UnknownNameError, match="valid tasks"):
        reset_task("cups_juggle", seed=0)


def test_listing_tasks_of_an_unknown_scene_names_the_valid_scenes():
    with pytest.raises(
        UnknownNameError, match="valid scenes: bottles, cups, dishes, jenga, mugs, spelling_blocks"
    ):
        list_tasks("garage")


def sample_dict(name: str = "cups_unstack", seed: int = 2) -> dict:
    _, sample = reset_task(name, seed=seed)
    return json.loads(sample.to_json())


def test_sample_of_an_unknown_task_names_the_valid_tasks():
    raw = sample_dict()
    raw["task"] = "cups_topple"
    with pytest.raises(UnknownNameError, match="valid tasks: bottles_stand_on_mark, bottles_toss_in_bin"):
        reconstruct(raw)


def test_sample_with_the_wrong_scene_names_the_task_scene():
    raw = sample_dict()
    raw["scene"] = "mugs"
    with pytest.raises(InvalidTaskSample, match="uses scene 'cups'"):
        reconstruct(raw)


def test_sample_of_another_task_of_the_same_scene_is_rejected():
    raw = sample_dict("cups_unstack")
    raw["task"] = "cups_pyramid"  # nested layout: draws values a pyramid sample does not have
    with pytest.raises(InvalidTaskSample, match="has no value"):
        reconstruct(raw)


def test_sample_missing_a_value_names_it():
    raw = sample_dict()
    del raw["values"]["cups/slope"]
    with pytest.raises(InvalidTaskSample, match="cups/slope"):
        reconstruct(raw)


def test_sample_with_an_extra_value_names_it():
    raw = sample_dict()
    raw["values"]["cups/glitter"] = 1.0
    with pytest.raises(InvalidTaskSample, match="cups/glitter"):
        reconstruct(raw)


def test_sample_with_a_bad_version_names_the_supported_one():
    raw = sample_dict()
    raw["version"] = SAMPLE_SCHEMA_VERSION + 1
    with pytest.raises(InvalidTaskSample, match=f"reads version {SAMPLE_SCHEMA_VERSION}"):
        reconstruct(raw)


def test_sample_with_unknown_fields_or_bad_json_is_rejected():
    raw = sample_dict()
    raw["colour"] = "red"
    with pytest.raises(InvalidTaskSample, match="known: "):
        reconstruct(raw)
    with pytest.raises(InvalidTaskSample, match="not valid JSON"):
        reconstruct("{task: cups")
    with pytest.raises(InvalidTaskSample, match="lacks fields"):
        reconstruct({"task": "cups_unstack"})


def test_sample_with_a_choice_outside_the_options_lists_them():
    raw = sample_dict("spelling_blocks_spelling")
    raw["values"]["spelling/word"] = "XYZZY"
    with pytest.raises(InvalidTaskSample, match="CAT"):
        reconstruct(raw)
    raw = sample_dict("bottles_toss_in_bin")
    raw["values"]["bottle_0/shape"] = "barrel"
    with pytest.raises(InvalidTaskSample, match="round"):
        reconstruct(raw)


def test_samples_round_trip_through_json_exactly():
    for name in ALL_TASKS:
        _, sample = reset_task(name, seed=9)
        back = TaskSample.from_json(sample.to_json())
        assert dataclasses.asdict(back) == dataclasses.asdict(sample)


@pytest.mark.slow
@pytest.mark.parametrize("name", ALL_TASKS)
def test_every_task_steps_ten_seconds_of_sim_time_without_instability(name):
    """10 s (600 ticks) from a fresh reset with the arms swaying above the table: no NaN, nothing flies off,
    nothing falls through the table. Contact-heavy motion per scene is in test_scenes."""
    scene, _ = reset_task(name, seed=5)
    home = home_qpos()
    sway = np.zeros(56)
    sway[[0, 28]] = 0.15  # both arms' joint1 (yaw)
    for tick in range(600):
        scene.step(home + np.sin(2 * np.pi * tick / 240) * sway)
        assert np.all(np.isfinite(scene.data.qpos)), f"NaN at tick {tick}"
    free = [i for i, o in enumerate(scene.objects) if o.free]
    pos = scene.object_positions()[free]
    assert np.all(pos[:, 2] > -0.02), "an object fell through the table"
    assert np.all(np.abs(pos[:, :2] - [0.4, 0.0]) < 0.5), "an object left the table"
    dofs = [scene.model.jnt_dofadr[scene.model.body_jntadr[scene.object_body_ids[i]]] for i in free]
    speed = np.array([np.linalg.norm(scene.data.qvel[d : d + 3]) for d in dofs])
    assert speed.max() < 0.2, f"objects still moving at {speed.max():.2f} m/s after 10 s"
