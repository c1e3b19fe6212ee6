"""Scenes and their procedural assets: every scene builds in every layout, rests when left alone, and steps
10 s of sim time with both hands pressing into and sweeping through its objects without instability."""

import dataclasses

import mujoco
import numpy as np
import pytest

from spd_sim import _motion as motion
from spd_sim import joints
from spd_sim._assets import blocks, bottles, cups, dishes, mugs
from spd_sim._contacts import hand_object_contacts, touching_bodies, touching_geoms
from spd_sim._errors import UnknownNameError
from spd_sim._physics import DEFAULT_PHYSICS
from spd_sim._robot import home_qpos
from spd_sim._sampling import Sampler
from spd_sim._scene import Scene, SceneConfig
from spd_sim._scenes.registry import SCENES, scene_builder, scene_names
from spd_sim._tasks import build_scene, reset_task
from spd_sim.rates import CONTROL_HZ

LAYOUTS = [
    ("bottles", {}),
    ("bottles", {"n_bottles": 6}),
    ("cups", {}),
    ("cups", {"stacks": [6]}),
    ("cups", {"layout": "pyramid"}),
    ("cups", {"layout": "scattered"}),
    ("dishes", {}),
    ("dishes", {"layout": "racked", "n_plates": 4}),
    ("jenga", {}),
    ("jenga", {"layout": "loose", "n_bricks": 12}),
    ("mugs", {"n_mugs": 4}),
    ("spelling_blocks", {}),
    ("spelling_blocks", {"word": True}),
    ("spelling_blocks", {"layout": "tray", "n_blocks": 12}),
    ("spelling_blocks", {"n_blocks": 6, "uniform_edge": True}),
]
"""(scene, options) pairs covering every layout."""

AWAKE = SceneConfig(physics=dataclasses.replace(DEFAULT_PHYSICS, sleep=False))
"""Resting contacts are only reported between awake bodies: tests that inspect them keep everything awake."""

BOX_LOW_M = np.array([-0.10, -0.80, -0.02])
BOX_HIGH_M = np.array([0.90, 0.80, 0.90])
"""Objects stay above the table top (2 cm tolerance) and inside this box, or they fell or flew off."""


def free_object_qvel(scene: Scene) -> np.ndarray:
    """(n_free, 6) world linear and angular velocities of the free objects."""
    out = []
    for o in scene.objects:
        if o.free:
            adr = scene.model.jnt_dofadr[scene.model.body_jntadr[scene.model.body(o.body).id]]
            out.append(scene.data.qvel[adr : adr + 6])
    return np.array(out)


def assert_stable(scene: Scene, max_speed_m_s: float = 3.0) -> None:
    assert np.all(np.isfinite(scene.data.qpos)), "NaN in qpos"
    free = [i for i, o in enumerate(scene.objects) if o.free]
    pos = scene.object_positions()[free]
    inside = np.all((pos > BOX_LOW_M) & (pos < BOX_HIGH_M), axis=1)
    assert inside.all(), (
        f"objects left the table box: {[scene.objects[free[i]].body for i in np.flatnonzero(~inside)]}"
    )
    speed = np.linalg.norm(free_object_qvel(scene)[:, :3], axis=1)
    assert speed.max() < max_speed_m_s, f"object flying off at {speed.max():.2f} m/s"


def touch_trajectory(scene: Scene, seconds: float) -> np.ndarray:
    """(n_ticks, 56) commands: each hand goes above the free object on its side, lowers its fingers onto it
    (the fingers point +x, about 3 cm below the wrist), sweeps across it while closing, and rises again."""
    free = [i for i, o in enumerate(scene.objects) if o.free]
    pos = scene.object_positions()[free]
    top = np.array(
        [
            max(
                scene.data.geom_xpos[g, 2]
                for g in range(scene.model.ngeom)
                if scene.model.geom_bodyid[g] == b
            )
            for b in scene.object_body_ids[free]
        ]
    )
    targets = {"left": int(np.argmax(pos[:, 1])), "right": int(np.argmin(pos[:, 1]))}

    def wrist(side: str, dx: float, dy: float, dz: float) -> np.ndarray:
        k = targets[side]
        z = max(top[k] + 0.02, 0.05)
        return np.array([pos[k, 0] - 0.15 + dx, pos[k, 1] + dy, z + dz])

    sweep = {"left": -0.05, "right": 0.05}
    waypoints = [
        {s: wrist(s, 0.0, 0.0, 0.12) for s in joints.SIDES},
        {s: wrist(s, 0.0, 0.0, 0.0) for s in joints.SIDES},
        {s: wrist(s, 0.04, sweep[s], -0.01) for s in joints.SIDES},
        {s: wrist(s, 0.06, -sweep[s], 0.0) for s in joints.SIDES},
        {s: wrist(s, 0.0, 0.0, 0.15) for s in joints.SIDES},
    ]
    n_ticks = int(seconds * CONTROL_HZ)
    traj = motion.reach_trajectory(scene.model, waypoints, n_ticks // len(waypoints))
    traj = np.vstack([traj, np.repeat(traj[-1:], max(0, n_ticks - len(traj)), axis=0)])[:n_ticks]
    # Close the fingers halfway while sweeping (ticks 40 %-80 %).
    closed = joints.clip_to_limits(home_qpos() + 0.5 * (joints.JOINT_LIMITS_RAD[:, 1] - home_qpos()))
    grip = np.clip((np.arange(n_ticks) / n_ticks - 0.4) * 5, 0, 1) * (np.arange(n_ticks) < 0.8 * n_ticks)
    for hand in (joints.LEFT_HAND, joints.RIGHT_HAND):
        traj[:, hand] = (1 - grip[:, None]) * traj[:, hand] + grip[:, None] * closed[hand]
    return traj


def test_scene_registry_holds_the_six_scenes():
    assert scene_names() == ["bottles", "cups", "dishes", "jenga", "mugs", "spelling_blocks"]
    assert set(SCENES) == set(scene_names())


def test_unknown_scene_names_the_valid_scenes():
    with pytest.raises(
        UnknownNameError, match="valid scenes: bottles, cups, dishes, jenga, mugs, spelling_blocks"
    ):
        scene_builder("kitchen")
    with pytest.raises(UnknownNameError):
        build_scene("kitchen")


@pytest.mark.parametrize(("name", "options"), LAYOUTS, ids=[f"{n}-{o}" for n, o in LAYOUTS])
def test_every_layout_builds_and_rests_when_left_alone(name, options):
    scene = build_scene(name, seed=5, options=options)
    assert scene.objects and all(scene.object_body_ids >= 0)
    assert [o.instance_id for o in scene.objects] == list(range(1, len(scene.objects) + 1))
    for o in scene.objects:
        has_free_joint = scene.model.body_jntnum[scene.model.body(o.body).id] == 1
        assert has_free_joint == o.free, o.body
    start = scene.object_positions()
    for _ in range(30):  # 0.5 s
        scene.step()
    assert_stable(scene, max_speed_m_s=0.2)
    delta = scene.object_positions() - start
    moved = np.linalg.norm(delta[:, :2], axis=1)
    # Plates start upright in a slot wider than they are deep and settle into their lean against a pin.
    # A padded Jenga tower (stiff pads, `spd_sim._assets.jenga`) leans into its bricks' +-0.4 mm height
    # tolerance while it settles: up to ~11 mm at the top of the 27 cm tower, then it stands.
    tolerance_m = 0.02 if options.get("layout") == "racked" else 0.005
    if name == "jenga" and options.get("layout", "tower") == "tower":
        tolerance_m = 0.015
    assert moved.max() < tolerance_m, (
        f"{scene.objects[int(np.argmax(moved))].body} slid {moved.max():.4f} m at rest"
    )
    # Soft contacts sink ~0.8 mm each under load (MuJoCo's default solref): an 18-layer tower settles ~14 mm.
    assert np.abs(delta[:, 2]).max() < 0.016


def test_unknown_layouts_and_counts_name_the_valid_choices():
    with pytest.raises(ValueError, match="valid"):
        build_scene("cups", options={"layout": "heap"})
    with pytest.raises(ValueError, match="valid"):
        build_scene("dishes", options={"layout": "sink"})
    with pytest.raises(ValueError, match="1 to 2 plates"):
        build_scene("dishes", options={"n_plates": 3})
    with pytest.raises(ValueError, match="tray holds 12"):
        build_scene("spelling_blocks", options={"layout": "tray", "n_blocks": 13})


TEN_SECOND_LAYOUTS = {"jenga": {"layout": "loose", "n_bricks": 12}}
"""The 54-brick tower knocked over by both hands runs at ~100 steps/s on 2 shared cores (400+ contacts):
too slow for 10 s here. The tower gets its 0.5 s rest test above and its contact benchmark in `spd bench
sim`; the 10 s test runs the same bricks loose."""


@pytest.mark.parametrize("name", ["bottles", "cups", "dishes", "jenga", "mugs", "spelling_blocks"])
def test_scene_steps_ten_seconds_with_the_hands_touching_objects(name):
    scene = build_scene(name, seed=1, options=TEN_SECOND_LAYOUTS.get(name))
    traj = touch_trajectory(scene, seconds=10.0)
    touched = set()
    for t, command in enumerate(traj):
        scene.step(command)
        if t % 10 == 0:
            for bodies in hand_object_contacts(scene).values():
                touched |= bodies
            assert_stable(scene)
    assert_stable(scene)
    assert touched, "the hands never touched an object: the test would not exercise contact"


# Assets


def test_every_letter_has_a_distinct_glyph():
    glyphs = {c: blocks.glyph_bitmap(c).tobytes() for c in blocks.ALPHABET}
    assert len(set(glyphs.values())) == 26
    assert all(blocks.glyph_bitmap(c).shape == (7, 5) for c in blocks.ALPHABET)
    with pytest.raises(UnknownNameError, match="valid letters: A, B, C"):
        blocks.glyph_bitmap("1")


def test_letter_texture_shows_the_glyph_in_ink_on_every_face():
    data = blocks.cube_texture_data("A", (0.2, 0.4, 0.85))
    n = blocks.TEXTURE_FACE_PX
    assert data.shape == (6 * n, n, 3) and data.dtype == np.uint8
    ink = np.round(np.array(blocks.LETTER_INK) * 255).astype(np.uint8)
    per_face = (data == ink).all(axis=2).reshape(6, n, n).sum(axis=(1, 2))
    assert np.all(per_face == blocks.glyph_bitmap("A").sum() * blocks.GLYPH_SCALE**2)


def test_vowels_and_consonants_get_disjoint_colour_families():
    sampler = Sampler(seed=0)
    vowel = {blocks.sample_block(sampler, f"v{i}", "AEIOU"[i % 5]).color_rgb for i in range(40)}
    consonant = {blocks.sample_block(sampler, f"c{i}", "BCDFG"[i % 5]).color_rgb for i in range(40)}
    warm = all(r > b for r, _, b in vowel)
    cool = all(b > r for r, _, b in consonant)
    assert warm and cool


def test_block_textures_reach_the_compiled_model():
    scene = build_scene("spelling_blocks", seed=2, options={"word": True})
    m = scene.model
    assert m.ntex >= len(scene.objects)
    letter = scene.objects[0].kind.removeprefix("block_")
    tex = m.texture(f"{scene.objects[0].body}_tex")
    start, n = int(m.tex_adr[tex.id]), int(m.tex_width[tex.id])
    compiled = m.tex_data[start : start + 6 * n * n * 3].reshape(6 * n, n, 3)
    np.testing.assert_array_equal(compiled, blocks.cube_texture_data(letter, _block_color(scene, 0)))


def _block_color(scene: Scene, i: int) -> tuple[float, float, float]:
    return tuple(float(c) for c in scene.model.geom(f"block_{i:02d}_geom").rgba[:3])


def test_nested_cup_walls_never_touch_for_any_sampled_cup():
    for seed in range(300):
        params = cups.sample_cup_set(Sampler(seed=seed), "cups")
        assert params.nest_gap_m > 5e-4, params
        assert params.nest_pitch_m > 0.015


def test_nested_cups_rest_on_their_nubs_not_their_walls():
    scene = build_scene("cups", seed=3, options={"stacks": [6]}, config=AWAKE)
    for _ in range(30):
        scene.step()
    for k in range(1, 6):  # mouth down: cup k's lip rests on the nubs of cup k - 1 inside it
        lower = {g for g in touching_geoms(scene, f"cup_{k}") if g.startswith(f"cup_{k - 1}_")}
        upper = {g for g in touching_geoms(scene, f"cup_{k - 1}") if g.startswith(f"cup_{k}_")}
        assert lower and all("_nub_" in g for g in lower), (k, lower)
        assert upper and all("_lip_" in g for g in upper), (k, upper)


def test_mug_handle_leaves_room_for_a_hook():
    for seed in range(200):
        p = mugs.sample_mug(Sampler(seed=seed), "mug")
        assert p.handle_reach_m > 2 * mugs.HOOK_RADIUS_M + 0.01
        assert 2 * p.handle_half_height_m > 2 * mugs.HOOK_RADIUS_M + 0.02


def set_free_pose(scene: Scene, body: str, pos: np.ndarray, quat: np.ndarray) -> None:
    adr = scene.model.jnt_qposadr[scene.model.body_jntadr[scene.model.body(body).id]]
    scene.data.qpos[adr : adr + 3] = pos
    scene.data.qpos[adr + 3 : adr + 7] = quat
    dof = scene.model.jnt_dofadr[scene.model.body_jntadr[scene.model.body(body).id]]
    scene.data.qvel[dof : dof + 6] = 0.0
    mujoco.mj_forward(scene.model, scene.data)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_a_mug_hung_by_its_handle_stays_on_the_hook(seed):
    scene, sample = reset_task("mugs_hang_mug", seed=seed, config=AWAKE)
    mug = mugs.sample_mug(Sampler(values=sample.values), "mug_0")
    tree = scene.model.body(mugs.TREE_NAME).id
    pos, quat = mugs.hanging_pose(scene.data.xpos[tree], scene.data.xmat[tree], seed % len(mugs.HOOKS), mug)
    set_free_pose(scene, "mug_0", pos, quat)
    for _ in range(90):  # 1.5 s: it drops 2 mm onto the hook, swings and settles
        scene.step()
    hooks = set(mugs.hook_geom_names())
    assert hooks & touching_geoms(scene, "mug_0"), touching_bodies(scene, "mug_0")
    assert "world" not in touching_bodies(scene, "mug_0")
    assert np.linalg.norm(free_object_qvel(scene)[0]) < 0.5


def test_racked_plates_stand_in_their_slots():
    scene = build_scene("dishes", seed=4, options={"layout": "racked", "n_plates": 3}, config=AWAKE)
    for _ in range(60):
        scene.step()
    for i in range(3):
        normal_z = scene.data.xmat[scene.model.body(f"plate_{i}").id].reshape(3, 3)[2, 2]
        assert abs(normal_z) < 0.35, f"plate_{i} tipped over"
        assert dishes.RACK_NAME in touching_bodies(scene, f"plate_{i}")


def test_bottle_shapes_and_mug_handles_all_occur_and_physics_varies():
    sampler = Sampler(seed=0)
    bottle = [bottles.sample_bottle(sampler, f"b{i}") for i in range(60)]
    assert {b.shape for b in bottle} == set(bottles.SHAPES)
    handle = {mugs.sample_mug(sampler, f"m{i}").handle_shape for i in range(60)}
    assert handle == set(mugs.HANDLE_SHAPES)
    masses = [b.mass_kg for b in bottle]
    assert min(masses) < 0.1 < max(masses)


def test_objects_of_different_seeds_differ_in_size_mass_and_friction():
    a, b = build_scene("bottles", seed=0).model, build_scene("bottles", seed=1).model
    assert not np.array_equal(a.body_mass, b.body_mass)
    assert a.ngeom != b.ngeom or not np.array_equal(a.geom_size, b.geom_size)
    assert a.ngeom != b.ngeom or not np.array_equal(a.geom_friction, b.geom_friction)


def test_furniture_parts_do_not_collide_with_each_other():
    for name, furniture in (
        ("bottles", bottles.BIN_NAME),
        ("dishes", dishes.RACK_NAME),
        ("mugs", mugs.TREE_NAME),
    ):
        scene = build_scene(name, seed=0)
        m = scene.model
        ids = [g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body(furniture).id]
        assert ids and all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 1 for g in ids)
        assert m.body_weldid[m.body(furniture).id] == 0  # static


def test_place_object_teleports_a_free_object_at_rest_and_refuses_bad_poses():
    from spd_sim import InvalidInputError

    scene = build_scene("mugs", seed=0)
    body = scene.objects[0].body
    m, d = scene.model, scene.data
    joint = m.body_jntadr[m.body(body).id]
    adr, dof = m.jnt_qposadr[joint], m.jnt_dofadr[joint]
    d.qvel[dof : dof + 6] = 1.0
    half_turn_z = np.array([0.0, 0.0, 0.0, 2.0])  # not unit: normalised
    scene.place_object(body, [0.3, -0.1, 0.2], half_turn_z)
    assert np.allclose(d.xpos[m.body(body).id], [0.3, -0.1, 0.2])  # positions recomputed
    assert np.array_equal(d.qpos[adr : adr + 7], [0.3, -0.1, 0.2, 0.0, 0.0, 0.0, 1.0])
    assert not d.qvel[dof : dof + 6].any()
    scene.place_object(body, [0.31, -0.1, 0.2])  # orientation kept
    assert np.array_equal(d.qpos[adr + 3 : adr + 7], [0.0, 0.0, 0.0, 1.0])
    with pytest.raises(UnknownNameError, match=body):
        scene.place_object("no_such_object", [0.0, 0.0, 0.0])
    for pos in ([0.0, 0.0], [0.0, np.nan, 0.0]):
        with pytest.raises(InvalidInputError, match="pos_m"):
            scene.place_object(body, pos)
    for quat in ([0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [np.inf, 0.0, 0.0, 0.0]):
        with pytest.raises(InvalidInputError, match="quat_wxyz"):
            scene.place_object(body, [0.3, -0.1, 0.2], quat)
