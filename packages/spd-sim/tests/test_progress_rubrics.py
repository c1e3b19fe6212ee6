"""Progress rubrics: states built by placing objects (free-joint qpos), scores checked stage by stage,
including that later stages do not count before earlier ones."""

import numpy as np
import pytest

from spd_sim import _progress_rubrics as rubrics
from spd_sim._assets import cups, dishes, jenga, mugs
from spd_sim._errors import UnknownNameError
from spd_sim._progress_rubrics import RUBRICS, make_rubric
from spd_sim._robot import FINGERTIP_SITES
from spd_sim._sampling import Sampler
from spd_sim._scene import Scene
from spd_sim._tasks import get, list_tasks, reset_task


def place(scene: Scene, body: str, pos: np.ndarray, quat: np.ndarray | None = None) -> None:
    scene.place_object(body, pos, quat)


def body_pose(scene: Scene, body: str) -> tuple[np.ndarray, np.ndarray]:
    i = scene.model.body(body).id
    return scene.data.xpos[i].copy(), scene.data.xquat[i].copy()


def test_registry_names_every_evaluation_rubric():
    assert sorted(RUBRICS) == [
        "bottle_on_mark",
        "bottles_in_bin",
        "brick_relay",
        "cup_pyramids_of_three",
        "cup_stacking",
        "jenga",
        "mug_across",
        "mug_hanging",
        "plate_placing",
        "plate_racking",
        "sort_vowels_consonants",
        "spelling_first_letter",
        "spelling_word",
    ]
    used = {get(t).rubric for t in list_tasks()} - {None}
    # spelling_word scores the whole word; the spelling task keeps the first-letter rubric until its
    # scripted operator spells whole words reliably.
    assert used | {"spelling_word"} == set(RUBRICS)


def test_unknown_rubric_names_the_valid_rubrics():
    scene, _ = reset_task("bottles_toss_in_bin", seed=0)
    with pytest.raises(UnknownNameError, match="valid rubrics: bottle_on_mark, bottles_in_bin"):
        make_rubric("tidy_up", scene)


def test_bottles_score_one_each_inside_the_bin_and_nothing_above_it():
    scene, _ = reset_task("bottles_toss_in_bin", seed=2)
    rubric = make_rubric("bottles_in_bin", scene)
    assert rubric.update(scene) == 0 and rubric.max_score == 4
    bin_pos, _ = body_pose(scene, "bin")
    R = scene.data.xmat[scene.model.body("bin").id].reshape(3, 3)
    offsets = [(-0.045, -0.05), (0.045, -0.05), (-0.045, 0.05), (0.045, 0.05)]
    for i, (dx, dy) in enumerate(offsets):
        place(scene, f"bottle_{i}", bin_pos + R @ [dx, dy, 0.0] + [0.0, 0.0, 0.009])
        assert rubric.update(scene) == i + 1
    assert rubric.progress == (4, 4)
    place(scene, "bottle_3", bin_pos + [0.0, 0.0, rubric.rim_m + 0.05])  # above the rim: not in yet
    assert rubric.update(scene) == 3
    place(scene, "bottle_2", bin_pos + R @ [rubric.inner_half_xy_m[0] + 0.03, 0.0, 0.0] + [0, 0, 0.01])
    assert rubric.update(scene) == 2  # beside the bin


def plate_params(sample, i: int) -> dishes.PlateParams:
    return dishes.sample_plate(Sampler(values=sample.values), f"plate_{i}")


def test_plates_score_a_lift_then_a_rack_each():
    scene, sample = reset_task("dishes_rack_dishes", seed=1)
    rubric = make_rubric("plate_racking", scene)
    assert rubric.update(scene) == 0 and rubric.max_score == 4
    rack_pos, _ = body_pose(scene, dishes.RACK_NAME)
    rack_yaw = sample.values["dishes/rack_yaw_rad"]
    start, quat0 = body_pose(scene, "plate_0")
    place(scene, "plate_0", start + [0.0, 0.0, 0.10])
    assert rubric.update(scene) == 1  # lifted
    place(scene, "plate_0", start)
    assert rubric.update(scene) == 1  # the lift stays counted
    pos, quat = dishes.racked_plate_pose(dishes.RackParams(6), rack_pos, rack_yaw, 0, plate_params(sample, 0))
    place(scene, "plate_0", pos, quat)
    assert rubric.update(scene) == 2  # racked
    pos, quat = dishes.racked_plate_pose(dishes.RackParams(6), rack_pos, rack_yaw, 4, plate_params(sample, 1))
    place(scene, "plate_1", pos, quat)
    assert rubric.update(scene) == 4
    place(scene, "plate_1", rack_pos + [0.0, 0.0, 0.09], quat0)  # lying flat on the pins: not racked
    assert rubric.update(scene) == 3


def test_a_plate_held_in_the_rack_is_not_yet_racked(monkeypatch):
    scene, sample = reset_task("dishes_rack_dishes", seed=1)
    rubric = make_rubric("plate_racking", scene)
    rack_pos, _ = body_pose(scene, dishes.RACK_NAME)
    pos, quat = dishes.racked_plate_pose(
        dishes.RackParams(6), rack_pos, sample.values["dishes/rack_yaw_rad"], 2, plate_params(sample, 0)
    )
    place(scene, "plate_0", pos, quat)
    monkeypatch.setattr(rubrics, "hand_object_contacts", lambda s: {"left": {"plate_0"}, "right": set()})
    assert rubric.update(scene) == 1  # lifted, still held
    monkeypatch.undo()
    assert rubric.update(scene) == 2


def pyramid_poses(scene: Scene, sample) -> list[tuple[np.ndarray, np.ndarray]]:
    params = cups.sample_cup_set(Sampler(values=sample.values), "cups")
    positions = cups.pyramid_positions_m(params, np.array([0.42, 0.0]), np.pi / 2)
    return [(p, cups.INVERTED_QUAT) for p in positions]


def test_cups_score_destacking_and_cups_up_to_eight():
    scene, sample = reset_task("cups_pyramid", seed=4)
    rubric = make_rubric("cup_stacking", scene)
    assert rubric.max_score == 8 and rubric.nests == [[0, 1, 2], [3, 4, 5]]
    assert rubric.update(scene) == 0  # two mouth-down nests: their bottom cups are covered
    # cup_0 (a nest's innermost) leaves: cup_2 still sits over cup_1, so nest 1 is not apart yet (1 cup);
    # cup_1 leaves: nest 1 apart (+1) and 2 cups; cup_2: 3 cups; nest 2 likewise.
    expected = [1, 3, 4, 5, 7, 8]
    for i, ((pos, quat), score) in enumerate(zip(pyramid_poses(scene, sample), expected, strict=True)):
        place(scene, f"cup_{i}", pos, quat)
        assert rubric.update(scene) == score, i
    assert rubric.progress == (8, 8)
    assert rubric.stage_names()[-1].startswith("8 of 8")


def test_destacking_is_latched_and_needs_every_cup_of_the_nest_apart():
    scene, _ = reset_task("cups_pyramid", seed=4)
    rubric = make_rubric("cup_stacking", scene)
    start = {i: body_pose(scene, f"cup_{i}") for i in range(6)}
    place(scene, "cup_2", start[2][0] + [0.0, 0.0, 0.3])  # lifted far above its nest: no longer nested
    assert rubric.update(scene) == 0  # cup_1 still over cup_0
    place(scene, "cup_1", start[1][0] + [0.0, 0.15, 0.3])  # held in the air beside: cup_0 uncovered
    assert rubric.update(scene) == 2  # nest 1 apart, and cup_0 now counts as a bottom cup
    assert rubric.destacked.tolist() == [True, False]
    for i in (1, 2):  # put back: the move was made, the point stays; cup_0 is covered again
        place(scene, f"cup_{i}", *start[i])
    assert rubric.update(scene) == 1


@pytest.mark.parametrize("factor, nested", [(0.95, True), (1.05, False)])
def test_a_cup_is_nested_just_within_the_horizontal_bound(factor, nested):
    scene, _ = reset_task("cups_pyramid", seed=4)
    rubric = make_rubric("cup_stacking", scene)
    p0, _ = body_pose(scene, "cup_0")
    place(scene, "cup_2", p0 + [0.3, 0.0, 0.0])  # the top cup of nest 1 away: only cup_1 over cup_0
    p1, _ = body_pose(scene, "cup_1")
    place(scene, "cup_1", p1 + [factor * rubrics.NEST_XY_M, 0.0, 0.0])
    assert bool(rubric.nested_over(scene)[0, 1]) is nested
    rubric.update(scene)
    assert rubric.destacked.tolist() == [not nested, False]


@pytest.mark.parametrize("factor, nested", [(0.95, True), (1.05, False)])
def test_a_cup_is_nested_just_within_the_vertical_bound(factor, nested):
    scene, _ = reset_task("cups_pyramid", seed=4)
    rubric = make_rubric("cup_stacking", scene)
    p0, _ = body_pose(scene, "cup_0")
    place(scene, "cup_2", p0 + [0.3, 0.0, 0.0])
    dz = factor * rubrics.NEST_DZ_LEVELS * rubric.level_height_m
    place(scene, "cup_1", p0 + [0.0, 0.0, dz])
    assert bool(rubric.nested_over(scene)[0, 1]) is nested
    rubric.update(scene)
    assert rubric.destacked.tolist() == [not nested, False]


@pytest.mark.parametrize("factor, counted", [(0.95, True), (1.05, False)])
def test_a_bottom_cup_counts_just_within_the_level_tolerance(factor, counted):
    scene, sample = reset_task("cups_pyramid", seed=4)
    rubric = make_rubric("cup_stacking", scene)
    pos, quat = pyramid_poses(scene, sample)[0]
    place(scene, "cup_0", pos + [0.0, 0.0, factor * rubrics.LEVEL_Z_TOL_M], quat)
    assert rubric.placement(scene)[0] == int(counted)


@pytest.mark.parametrize("bound, inside", [(0, 1.05), (0, 0.95), (1, 0.95), (1, 1.05)])
def test_a_middle_cup_counts_just_within_its_support_distances(bound, inside):
    scene, sample = reset_task("cups_pyramid", seed=4)
    rubric = make_rubric("cup_stacking", scene)
    poses = pyramid_poses(scene, sample)
    # two bottom cups 2 s apart along x, the middle cup on their bisector at distance d from each
    s_m = 0.5 * rubric.support_dist_m[bound]
    centre = np.array([0.42, 0.0, poses[0][0][2]])
    place(scene, "cup_0", centre - [s_m, 0.0, 0.0], poses[0][1])
    place(scene, "cup_1", centre + [s_m, 0.0, 0.0], poses[1][1])
    d = inside * rubric.support_dist_m[bound]
    place(scene, "cup_3", np.array([0.42, np.sqrt(d * d - s_m * s_m), poses[3][0][2]]), poses[3][1])
    counted = rubric.support_dist_m[0] < d < rubric.support_dist_m[1]
    assert counted is ((bound, inside) in ((0, 1.05), (1, 0.95)))
    assert rubric.placement(scene)[:2] == (2, int(counted))


def test_upper_cups_need_their_supports():
    scene, sample = reset_task("cups_pyramid", seed=4)
    rubric = make_rubric("cup_stacking", scene)
    poses = pyramid_poses(scene, sample)
    place(scene, "cup_5", *poses[5])  # the top cup, floating with nothing under it
    place(scene, "cup_3", *poses[3])  # a middle cup without bottom cups
    assert rubric.placement(scene) == (0, 0, 0)
    place(scene, "cup_0", *poses[0])
    assert rubric.placement(scene) == (1, 0, 0)  # one support is not enough for the middle cup
    place(scene, "cup_1", *poses[1])
    assert rubric.placement(scene) == (2, 1, 0)  # two bottom cups carry cup_3; the top lacks its second
    up = poses[2][0].copy()
    place(scene, "cup_2", up, cups.UPRIGHT_QUAT)  # mouth up in the bottom row: does not count
    assert rubric.placement(scene) == (2, 1, 0)


def brick_axis(scene: Scene, k: int) -> np.ndarray:
    return scene.data.xmat[scene.model.body(f"brick_{k:02d}").id].reshape(3, 3)[:, 0].copy()


def test_jenga_scores_push_pull_and_top_in_order():
    scene, _ = reset_task("jenga_tower_extract", seed=0)
    rubric = make_rubric("jenga", scene)
    assert rubric.update(scene) == 0
    k = 8 * jenga.BRICKS_PER_LAYER + 1  # middle brick of layer 8
    start, quat = body_pose(scene, f"brick_{k:02d}")
    axis = brick_axis(scene, k)
    place(scene, f"brick_{k:02d}", start + 0.025 * axis)
    assert rubric.update(scene) == 1  # pushed out
    place(scene, f"brick_{k:02d}", start + 0.10 * axis)
    assert rubric.update(scene) == 2  # pulled free
    top = rubric.top_z_m(scene) + jenga.BRICK_SIZE_M[2] + 1e-3
    place(scene, f"brick_{k:02d}", np.array([*rubric.center_xy_m, top]), quat)
    assert rubric.update(scene) == 3  # on top, released, at rest
    other, _ = body_pose(scene, "brick_10")
    place(scene, "brick_10", other + [0.0, 0.08, 0.0])  # a brick knocked out of the tower: collapse
    assert rubric.update(scene) == 2


def test_jenga_block_on_top_of_a_settled_tower_counts():
    scene, _ = reset_task("jenga_tower_extract", seed=1)
    rubric = make_rubric("jenga", scene)
    for _ in range(30):  # the tower settles into its contacts
        scene.step()
        rubric.update(scene)
    k = 5 * jenga.BRICKS_PER_LAYER + 1
    start, quat = body_pose(scene, f"brick_{k:02d}")
    axis = brick_axis(scene, k)
    for push_m in (0.02, 0.1):
        place(scene, f"brick_{k:02d}", start + push_m * axis)
        rubric.update(scene)
    place(scene, f"brick_{k:02d}", np.array([*rubric.center_xy_m, rubric.top_z_m(scene) + 0.016]), quat)
    assert rubric.update(scene) == 3


def test_jenga_top_placement_without_a_push_scores_nothing():
    scene, _ = reset_task("jenga_tower_extract", seed=0)
    rubric = make_rubric("jenga", scene)
    k = 6 * jenga.BRICKS_PER_LAYER
    _, quat = body_pose(scene, f"brick_{k:02d}")
    place(scene, f"brick_{k:02d}", np.array([*rubric.center_xy_m, rubric.top_z_m(scene) + 0.02]), quat)
    assert rubric.update(scene) == 0
    start, _ = body_pose(scene, "brick_01")  # bottom layer: not a middle block
    place(scene, "brick_01", start + 0.03 * brick_axis(scene, 1))
    assert rubric.update(scene) == 0


def test_jenga_push_during_a_collapse_does_not_count():
    scene, _ = reset_task("jenga_tower_extract", seed=0)
    rubric = make_rubric("jenga", scene)
    a, _ = body_pose(scene, "brick_04")
    place(scene, "brick_04", a + [0.1, 0.1, 0.0])  # a lower brick knocked away
    k = 10 * jenga.BRICKS_PER_LAYER + 1
    start, _ = body_pose(scene, f"brick_{k:02d}")
    place(scene, f"brick_{k:02d}", start + 0.03 * brick_axis(scene, k))
    assert rubric.update(scene) == 0


def mug_on_fingertip(scene: Scene, side: str) -> None:
    tip = scene.data.site(FINGERTIP_SITES[side][2]).xpos.copy()
    place(scene, "mug_0", tip - [0.0, 0.0, 0.004], np.array([1.0, 0.0, 0.0, 0.0]))


def hang(scene: Scene, sample) -> None:
    params = mugs.sample_mug(Sampler(values=sample.values), "mug_0")
    tree = scene.model.body(mugs.TREE_NAME).id
    place(scene, "mug_0", *mugs.hanging_pose(scene.data.xpos[tree], scene.data.xmat[tree], 0, params))


def test_mug_scores_lift_handover_and_hook_in_order():
    scene, sample = reset_task("mugs_hang_mug", seed=0)
    rubric = make_rubric("mug_hanging", scene)
    assert rubric.update(scene) == 0
    mug_on_fingertip(scene, "left")
    assert rubric.update(scene) == 1  # lifted by the left hand
    mug_on_fingertip(scene, "right")
    assert rubric.update(scene) == 2  # handed over to the right hand
    hang(scene, sample)
    assert rubric.update(scene) == 3  # hung, nobody holds it
    place(scene, "mug_0", np.array([0.3, 0.0, 1e-4]), np.array([1.0, 0.0, 0.0, 0.0]))
    assert rubric.update(scene) == 2  # fell off the hook: the hung stage is a state, not an event


def test_mug_hung_without_handover_scores_only_what_happened():
    scene, sample = reset_task("mugs_hang_mug", seed=0)
    rubric = make_rubric("mug_hanging", scene)
    hang(scene, sample)
    assert rubric.update(scene) == 0  # teleported onto the hook: never lifted by a hand
    mug_on_fingertip(scene, "left")
    assert rubric.update(scene) == 1
    mug_on_fingertip(scene, "left")
    hang(scene, sample)
    assert rubric.update(scene) == 1  # hung by the same hand that lifted it: no handover


def test_mug_hook_check_needs_the_hook_inside_the_handle():
    scene, sample = reset_task("mugs_hang_mug", seed=0)
    rubric = make_rubric("mug_hanging", scene)
    hang(scene, sample)
    assert rubric.hook_through_handle(scene, 0)
    pos, quat = body_pose(scene, "mug_0")
    place(scene, "mug_0", pos + [0.0, 0.0, 0.06], quat)  # lifted clear above the hook
    assert not rubric.hook_through_handle(scene, 0)


def test_spelling_first_letter_needs_a_touch_before_it_counts_as_moved(monkeypatch):
    scene, _ = reset_task("spelling_blocks_spelling", seed=2)
    rubric = make_rubric("spelling_first_letter", scene)
    mark = rubrics.SpellingFirstLetter.MARK_XY_M
    p, q = body_pose(scene, rubric.body)
    # Teleported onto the mark without a hand: neither stage (the move must happen under a hand).
    place(scene, rubric.body, np.array([*mark, p[2]]), q)
    assert rubric.update(scene) == 0
    # Pushed there by a hand: moved (latched), then released on the mark: placed.
    monkeypatch.setattr(rubrics, "hand_object_contacts", lambda s: {"left": {rubric.body}, "right": set()})
    assert rubric.update(scene) == 1
    monkeypatch.setattr(rubrics, "hand_object_contacts", lambda s: {"left": set(), "right": set()})
    assert rubric.update(scene) == 2
    place(scene, rubric.body, np.array([mark[0] + 0.1, mark[1], p[2]]), q)
    assert rubric.update(scene) == 1, "placement is an end state, the move is latched"
    assert rubric.stage_names() == ("first letter moved", "first letter on the mark")


def test_spelling_word_counts_released_letters_on_their_slots_in_order(monkeypatch):
    scene, sample = reset_task("spelling_blocks_spelling", seed=1)  # BIRD: block_00..block_03
    rubric = make_rubric("spelling_word", scene)
    first = make_rubric("spelling_first_letter", scene)
    word = sample.values["spelling/word"]
    assert word == "BIRD" and rubric.max_score == 4 and rubric.update(scene) == 0
    assert rubric.stage_names() == (
        "1 letter placed",
        "2 letters placed",
        "3 letters placed",
        "4 letters placed",
    )
    edges = [float(sample.values[f"block_{i:02d}/edge_m"]) for i in range(4)]
    assert rubric.spacing_m == pytest.approx(max(edges) + rubrics.SpellingWord.GAP_M)
    np.testing.assert_allclose(rubric.slots_xy_m[0], rubrics.SpellingFirstLetter.MARK_XY_M)
    blocks = [f"block_{i:02d}" for i in range(4)]
    touching: set[str] = set()
    monkeypatch.setattr(rubrics, "hand_object_contacts", lambda s: {"left": set(touching), "right": set()})

    def put(body: str, xy: np.ndarray) -> None:
        p, q = body_pose(scene, body)
        place(scene, body, np.array([*xy, p[2]]), q)

    def slot(i: int) -> np.ndarray:
        # Robot at -x looking +x: its left-to-right is world +y to -y.
        return rubrics.SpellingFirstLetter.MARK_XY_M + np.array([0.0, -i * rubric.spacing_m])

    # Letters 1..3 on their slots, the first letter still away: nothing counts (in order).
    for i in (1, 2, 3):
        put(blocks[i], slot(i))
    touching.update(blocks)  # every block was touched by a hand once (latched)
    assert rubric.update(scene) == 0  # all held
    touching.clear()
    assert rubric.update(scene) == 0  # released, but the first slot is empty
    # Teleported onto the first slot, never touched: does not count.
    put(blocks[0], slot(0) + [0.01, 0.0])
    fresh = make_rubric("spelling_word", scene)
    assert fresh.update(scene) == 0
    assert rubric.update(scene) == 4
    assert first.update(scene) == 0  # (the first-letter rubric needs a move under a hand)
    # A held letter does not count, nor any after it.
    touching.add(blocks[2])
    assert rubric.update(scene) == 2
    touching.clear()
    assert rubric.update(scene) == 4
    # Out of order (B and I swapped): letter 0 fails, so nothing counts.
    put(blocks[0], slot(1))
    put(blocks[1], slot(0))
    assert rubric.update(scene) == 0
    # Back in order, but the third letter just over the tolerance off its slot: two letters.
    put(blocks[0], slot(0))
    put(blocks[1], slot(1))
    put(blocks[2], slot(2) + [rubrics.SpellingWord.PLACE_TOL_M + 0.005, 0.0])
    assert rubric.update(scene) == 2


def test_spelling_word_fills_doubled_letters_with_distinct_blocks(monkeypatch):
    scene, sample = reset_task("spelling_blocks_spelling", seed=7)
    assert sample.values["spelling/word"] == "TREE"
    rubric = make_rubric("spelling_word", scene)
    monkeypatch.setattr(rubrics, "hand_object_contacts", lambda s: {"left": set(), "right": set()})
    rubric.touched = {f"block_{i:02d}" for i in range(4)}
    for i in range(3):
        p, q = body_pose(scene, f"block_{i:02d}")
        place(scene, f"block_{i:02d}", np.array([*rubric.slots_xy_m[i], p[2]]), q)
    # One E block cannot fill both E slots.
    assert rubric.update(scene) == 3
    p, q = body_pose(scene, "block_03")
    place(scene, "block_03", np.array([*rubric.slots_xy_m[3], p[2]]), q)
    assert rubric.update(scene) == 4
