"""Contact queries: which hand touches which object, checked by placing objects on fingertips and by driving a
hand down onto a block, and against a plain loop over MjData.contact."""

import mujoco
import numpy as np
import pytest

from spd_sim import _motion as motion
from spd_sim import joints
from spd_sim._contacts import (
    NO_OBJECT,
    NO_SIDE,
    contact_index,
    hand_object_contacts,
    hands_touching,
    touching_bodies,
)
from spd_sim._errors import UnknownNameError
from spd_sim._robot import FINGERTIP_SITES, PALM_BODIES
from spd_sim._scene import Scene
from spd_sim._tasks import build_scene


@pytest.fixture(scope="module")
def scene() -> Scene:
    return build_scene("spelling_blocks", seed=0, options={"n_blocks": 4})


def place(scene: Scene, body: str, pos: np.ndarray) -> None:
    scene.place_object(body, pos, [1.0, 0.0, 0.0, 0.0])


def naive_hand_object_contacts(scene: Scene) -> dict[str, set[str]]:
    """Reference: loop over contacts, walk each geom's body up to a palm or an object body."""
    m, d = scene.model, scene.data
    palms = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, PALM_BODIES[s]): s for s in joints.SIDES}
    objects = {int(b): o.body for b, o in zip(scene.object_body_ids, scene.objects, strict=True)}

    def owner(body: int, table: dict):
        while body != 0:
            if body in table:
                return table[body]
            body = m.body_parentid[body]
        return None

    out = {s: set() for s in joints.SIDES}
    for c in d.contact[: d.ncon]:
        if c.exclude != 0 or c.dist > 0:
            continue
        b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
        for hb, ob in ((b1, b2), (b2, b1)):
            side, obj = owner(hb, palms), owner(ob, objects)
            if side and obj:
                out[side].add(obj)
    return out


def test_objects_on_the_table_touch_no_hand(scene):
    scene.reset()
    assert hand_object_contacts(scene) == {"left": set(), "right": set()}


def test_a_block_on_a_left_fingertip_touches_the_left_hand_only(scene):
    scene.reset()
    tip = scene.data.site(FINGERTIP_SITES["left"][1]).xpos.copy()
    place(scene, "block_00", tip - [0.0, 0.0, 0.015])
    assert hand_object_contacts(scene) == {"left": {"block_00"}, "right": set()}
    assert hands_touching(scene, "block_00") == {"left"}
    assert hands_touching(scene, "block_01") == set()


def test_two_blocks_on_both_hands_are_reported_per_side(scene):
    scene.reset()
    place(scene, "block_01", scene.data.site(FINGERTIP_SITES["right"][2]).xpos - [0.0, 0.0, 0.015])
    place(scene, "block_02", scene.data.site(FINGERTIP_SITES["left"][0]).xpos - [0.0, 0.0, 0.015])
    got = hand_object_contacts(scene)
    assert got == {"left": {"block_02"}, "right": {"block_01"}}
    assert got == naive_hand_object_contacts(scene)


def test_arm_links_and_the_table_do_not_count_as_hand_or_object(scene):
    index = contact_index(scene)
    m = scene.model
    for g in range(m.ngeom):
        body = m.body(m.geom_bodyid[g]).name
        if body.startswith(("left_link", "right_link", "left_arm", "right_arm")) or body == "world":
            assert index.geom_side[g] == NO_SIDE and index.geom_object[g] == NO_OBJECT, body
    hand_geoms = index.geom_side != NO_SIDE
    assert hand_geoms.sum() > 40  # palm + finger links of both hands
    assert set(index.geom_side[hand_geoms]) == {0, 1}
    assert set(index.geom_object[index.geom_object != NO_OBJECT]) == set(range(len(scene.objects)))


def test_unknown_object_names_the_scene_objects(scene):
    with pytest.raises(UnknownNameError, match="valid objects: block_00, block_01"):
        hands_touching(scene, "mug_0")
    with pytest.raises(UnknownNameError):
        touching_bodies(scene, "nothing")


def fingertip_after(scene: Scene, q: np.ndarray, site: str) -> np.ndarray:
    """World position of `site` with the robot at joint vector `q` (kinematics only, scratch data)."""
    data = mujoco.MjData(scene.model)
    data.qpos[scene.qpos_adr] = q
    mujoco.mj_kinematics(scene.model, data)
    return data.site(site).xpos.copy()


def test_driving_the_right_hand_onto_a_block_reports_the_contact():
    scene = build_scene("spelling_blocks", seed=3, options={"n_blocks": 1})
    tip = FINGERTIP_SITES["right"][2]  # middle finger
    edge = 2 * scene.model.geom("block_00_geom").size[2]
    # Lower the right wrist straight down from home until the middle fingertip would end 1 cm inside the
    # block's top face, then put the block on the table under that fingertip.
    wrist = scene.data.site("right_wrist_site").xpos.copy()
    target = wrist - [0.0, 0.0, 0.15]
    for _ in range(3):
        q = motion.wrist_ik(scene.model, {"right": target})
        end = fingertip_after(scene, q, tip)
        target[2] += (edge - 0.01) - end[2]
    q = motion.wrist_ik(scene.model, {"right": target})
    end = fingertip_after(scene, q, tip)
    place(scene, "block_00", np.array([end[0], end[1], edge / 2 + 1e-4]))
    scene.initial_state = scene.get_state()
    traj = motion.reach_trajectory(scene.model, [{"right": target}], 90)
    seen = []
    for command in traj:
        scene.step(command)
        got = hand_object_contacts(scene)
        assert got == naive_hand_object_contacts(scene)
        seen.append(got)
    assert not seen[0]["right"]  # it starts free: the contact comes from the motion
    assert any(s["right"] == {"block_00"} for s in seen)
    assert all(not s["left"] for s in seen)
