"""Jenga physics the operator feels, with the contact pads (`spd_sim._assets.jenga`) against plain box bricks.

The pads halve the tower's contacts (and the no-slip cost falls with their square); these tests pin that the
tower still behaves like the box-brick tower: it stands untouched, survives a push without exploding, the
pushed brick slides out, and its path stays within `PATH_TOLERANCE_M` of the box-brick reference's.
"""

import dataclasses

import numpy as np
import pytest

from spd_sim import _bench as bench
from spd_sim._assets import jenga
from spd_sim._errors import UnknownNameError
from spd_sim._physics import DEFAULT_PHYSICS
from spd_sim._scene import Scene, SceneConfig
from spd_sim._tasks import build_scene

AWAKE = SceneConfig(physics=dataclasses.replace(DEFAULT_PHYSICS, sleep=False))
N_CROSSINGS = (jenga.N_LAYERS - 1) * jenga.BRICKS_PER_LAYER**2  # 153 brick-on-brick crossings

STAND_TOLERANCE_M = 3e-3
"""Untouched for 60 s (SPD's physics, sleeping on): no brick moves more than this after the 1 s settling.
Measured: 0 (the settled tower sleeps); awake, the pad tower moves 2.2 mm in 60 s, the box tower 1.7 mm."""
AWAKE_STAND_TOLERANCE_M = 2.5e-3
"""Awake (no sleeping) for 5 s after settling. Measured: ~1.3 mm (pads), ~1.8 mm (box bricks)."""
PATH_TOLERANCE_M = 0.012
"""The pushed brick's position, every tick of the push, against the box-brick reference (SPD's physics,
sleeping on). Measured: 10.9 mm, at the end of the push (pad brick 36 mm out, box brick 29 mm out and 9 mm
lower: the box tower sinks and tilts more under the finger); with sleeping off 4.2 mm."""
SLIDE_OUT_M = 0.02
"""The bench's push (index fingertip 35 mm past the brick's near end) slides the brick at least this far."""
MAX_SPEED_M_S = 1.5
"""No brick faster than this at any tick of the push: nothing explodes (a finger pushes at ~3 cm/s)."""


def tower(contacts: str, config: SceneConfig = SceneConfig()) -> Scene:
    return build_scene(
        "jenga", seed=0, options={"layout": "tower", "brick_contacts": contacts}, config=config
    )


def settle(scene: Scene, seconds: float) -> None:
    while scene.data.time < seconds - 1e-9:
        scene.step()


def brick_speeds(scene: Scene) -> np.ndarray:
    m, d = scene.model, scene.data
    adr = m.jnt_dofadr[m.body_jntadr[scene.object_body_ids]]
    return np.array([np.linalg.norm(d.qvel[a : a + 3]) for a in adr])


@pytest.mark.parametrize(("contacts", "low", "high"), [("pads", 1.0, 2.2), ("box", 3.2, 4.2)])
def test_pads_halve_the_contacts_per_crossing(contacts, low, high):
    scene = tower(contacts, AWAKE)
    settle(scene, 0.5)
    bricks = np.isin(
        scene.model.geom_bodyid[[c.geom1 for c in scene.data.contact[: scene.data.ncon]]],
        scene.object_body_ids,
    )
    bricks &= np.isin(
        scene.model.geom_bodyid[[c.geom2 for c in scene.data.contact[: scene.data.ncon]]],
        scene.object_body_ids,
    )
    per_crossing = int(bricks.sum()) / N_CROSSINGS
    assert low <= per_crossing <= high


def test_padded_brick_keeps_the_box_envelope_and_mass():
    pads, box = tower("pads"), tower("box")
    for scene in (pads, box):
        assert scene.model.body("brick_00").id in scene.object_body_ids
    np.testing.assert_allclose(
        pads.model.body_mass[pads.object_body_ids], box.model.body_mass[box.object_body_ids]
    )
    np.testing.assert_allclose(pads.object_positions(), box.object_positions())
    g = pads.model.geom("brick_00_geom").id
    gb = box.model.geom("brick_00_geom").id
    # Box shortened by the pad protrusion at the bottom; the pads' lowest points are the old bottom face.
    assert pads.model.geom_size[g, 2] == pytest.approx(
        box.model.geom_size[gb, 2] - jenga.PAD_PROTRUSION_M / 2
    )
    pad = pads.model.geom("brick_00_pad0").id
    bottom = pads.model.geom_pos[pad, 2] - jenga.PAD_RADIUS_M
    assert bottom == pytest.approx(-box.model.geom_size[gb, 2])


def test_unknown_brick_contact_model_names_the_valid_ones():
    with pytest.raises(UnknownNameError, match="box, pads"):
        build_scene("jenga", options={"brick_contacts": "spheres"})


def test_tower_stands_60_s_untouched():  # ~9 s (asleep after ~1 s); ~35 s on a heavily loaded machine
    scene = tower("pads")
    settle(scene, 1.0)
    start = scene.object_positions()
    settle(scene, 60.0)
    moved = np.linalg.norm(scene.object_positions() - start, axis=1)
    assert moved.max() <= STAND_TOLERANCE_M


def test_awake_tower_stands_5_s():
    scene = tower("pads", AWAKE)
    settle(scene, 0.5)
    start = scene.object_positions()
    settle(scene, 5.5)
    assert np.linalg.norm(scene.object_positions() - start, axis=1).max() <= AWAKE_STAND_TOLERANCE_M


def push_path(contacts: str) -> tuple[np.ndarray, np.ndarray, float]:
    """(n_ticks, 3) pushed-brick displacement [m], its push axis, and the fastest brick speed [m/s]."""
    scene = tower(contacts)
    body, axis, _ = bench.push_target(scene)
    bid = scene.model.body(body).id
    start = scene.data.xpos[bid].copy()
    path, fastest = [], 0.0
    for command in bench.push_trajectory(scene, 3.0):
        scene.step(command)
        assert np.all(np.isfinite(scene.data.qpos))
        path.append(scene.data.xpos[bid] - start)
        fastest = max(fastest, float(brick_speeds(scene).max()))
    return np.array(path), axis, fastest


@pytest.fixture(scope="module")
def pushes() -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    return {c: push_path(c) for c in ("pads", "box")}


@pytest.mark.slow  # the box-brick reference push: ~40 s alone (3 s of sim at ~250 steps/s, twice)
def test_pushed_brick_slides_out_and_nothing_explodes(pushes):
    path, axis, fastest = pushes["pads"]
    assert path[-1] @ axis >= SLIDE_OUT_M
    assert fastest <= MAX_SPEED_M_S


@pytest.mark.slow
def test_pushed_brick_path_within_tolerance_of_box_bricks(pushes):
    pads, _, _ = pushes["pads"]
    box, axis, _ = pushes["box"]
    assert box[-1] @ axis >= SLIDE_OUT_M  # the reference push does push the brick out
    assert np.linalg.norm(pads - box, axis=1).max() <= PATH_TOLERANCE_M
