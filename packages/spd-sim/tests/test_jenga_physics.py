"""Jenga physics the operator feels, with the contact pads (`spd_sim._assets.jenga`) against plain box bricks.

The pads halve the tower's contacts (and the no-slip cost falls with their square); these tests pin that the
tower still behaves like the box-brick tower: it stands untouched, survives a push without exploding, the
pushed brick slides out, and its path stays within `PATH_TOLERANCE_M` of the box-brick reference's. Each
threshold is also checked from the other side: a model known to be wrong (pads at MuJoCo's default contact
softness; the earlier +-0.4 mm brick heights with critically damped pads) fails the same check.
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spd_sim import _bench as bench
from spd_sim._assets import jenga
from spd_sim._errors import UnknownNameError
from spd_sim._physics import DEFAULT_PHYSICS
from spd_sim._scene import Scene, SceneConfig
from spd_sim._tasks import build_scene

AWAKE = SceneConfig(physics=dataclasses.replace(DEFAULT_PHYSICS, sleep=False))
N_CROSSINGS = (jenga.N_LAYERS - 1) * jenga.BRICKS_PER_LAYER**2  # 153 brick-on-brick crossings
ROBOT_DOFS = 56

STAND_TOLERANCE_M = 3e-3
"""Untouched for 60 s (SPD's physics, sleeping on): no brick moves more than this after the 1 s settling.
Measured: 0 on seeds 0-2 (the settled tower sleeps)."""
AWAKE_STAND_TOLERANCE_M = 1e-3
"""Awake (no sleeping) for 5 s after 0.5 s of settling. Measured: 0.17-0.48 mm (seeds 0-2); pads at MuJoCo's
default contact softness (solref 0.02, solimp 0.9-0.95): 25-36 mm (the tower walks and leans)."""
SETTLE_S = 0.5
"""A freshly built tower is asleep (only the robot's 56 dofs awake) within this much sim time, so an untouched
tower costs nothing after it. Measured: 0.23-0.42 s (seeds 0-7); with the earlier +-0.4 mm heights and
critically damped pads 0.18-1.88 s (seed 0: 1.88 s)."""
PATH_TOLERANCE_M = 0.008
"""The pushed brick's position, every tick of the push, against the box-brick reference (SPD's physics,
sleeping on). Measured: 5.8 mm (pad brick 33 mm out, box brick 32 mm); the first pads (0.5 mm, solimp
0.99-0.999, +-0.4 mm heights): 10.9 mm."""
SLIDE_OUT_M = 0.02
"""The bench's push (index fingertip 35 mm past the brick's near end) slides the brick at least this far."""
MAX_SPEED_M_S = 1.5
"""No brick faster than this at any tick of the push: nothing explodes (a finger pushes at ~3 cm/s)."""

SEEDS = st.integers(min_value=0, max_value=10_000)
FEW = settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def tower(contacts: str, config: SceneConfig = SceneConfig(), seed: int = 0) -> Scene:
    return build_scene(
        "jenga", seed=seed, options={"layout": "tower", "brick_contacts": contacts}, config=config
    )


def settle(scene: Scene, seconds: float) -> None:
    while scene.data.time < seconds - 1e-9:
        scene.step()


def brick_speeds(scene: Scene) -> np.ndarray:
    m, d = scene.model, scene.data
    adr = m.jnt_dofadr[m.body_jntadr[scene.object_body_ids]]
    return np.array([np.linalg.norm(d.qvel[a : a + 3]) for a in adr])


def awake_drift_m(scene: Scene, seconds: float = 5.0) -> float:
    """Largest brick displacement [m] over `seconds`, after 0.5 s of settling (the scene's own physics)."""
    settle(scene, 0.5)
    start = scene.object_positions()
    settle(scene, 0.5 + seconds)
    return float(np.linalg.norm(scene.object_positions() - start, axis=1).max())


def asleep_after_s(scene: Scene, limit_s: float = 2.0) -> float:
    """Sim time [s] at which only the robot is awake (inf if not within `limit_s`)."""
    while scene.data.time < limit_s:
        scene.step()
        if scene.data.nv_awake <= ROBOT_DOFS:
            return float(scene.data.time)
    return float("inf")


def soften_pads_to_mujoco_default(scene: Scene) -> None:
    """The compiled pads at MuJoCo's default contact softness (a model known to creep), from the initial state."""
    m = scene.model
    for g in range(m.ngeom):
        if "_pad" in m.geom(g).name:
            m.geom_solref[g] = (0.02, 1.0)
            m.geom_solimp[g, :2] = (0.9, 0.95)
    scene.set_state(scene.initial_state)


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


def test_standing_padded_tower_touches_only_pads():
    """The 1 mm pad protrusion keeps stacked boxes apart: no box-box contact between bricks once settled."""
    scene = tower("pads", AWAKE)
    settle(scene, 1.0)
    m, d = scene.model, scene.data
    names = [(m.geom(c.geom1).name, m.geom(c.geom2).name) for c in d.contact[: d.ncon]]
    brick_pairs = [n for n in names if n[0].startswith("brick_") and n[1].startswith("brick_")]
    assert brick_pairs
    assert all("_pad" in a or "_pad" in b for a, b in brick_pairs)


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


def test_brick_heights_within_their_tolerance_lengths_within_theirs():
    scene = tower("box")
    sizes = 2 * scene.model.geom_size[[scene.model.geom(f"brick_{i:02d}_geom").id for i in range(54)]]
    nominal = np.array(jenga.BRICK_SIZE_M)
    assert np.all(np.abs(sizes[:, 2] - nominal[2]) <= jenga.HEIGHT_TOLERANCE_M + 1e-12)
    assert np.all(np.abs(sizes[:, :2] - nominal[:2]) <= jenga.SIZE_TOLERANCE_M + 1e-12)
    # the draws use the whole range, not a fraction of it
    assert np.abs(sizes[:, 2] - nominal[2]).max() > 0.5 * jenga.HEIGHT_TOLERANCE_M


def test_naive_reference_bricks_are_098_boxes():
    scene = tower("naive")
    g = scene.model.geom("brick_00_geom").id
    np.testing.assert_allclose(
        2 * scene.model.geom_size[g, 1:], [0.98 * jenga.BRICK_SIZE_M[1], 0.98 * jenga.BRICK_SIZE_M[2]]
    )
    assert not any("_pad" in scene.model.geom(i).name for i in range(scene.model.ngeom))


def test_unknown_brick_contact_model_names_the_valid_ones():
    with pytest.raises(UnknownNameError, match="box, naive, pads"):
        build_scene("jenga", options={"brick_contacts": "spheres"})


@FEW
@given(seed=SEEDS)
def test_fresh_tower_is_asleep_within_the_settle_time(seed):
    assert asleep_after_s(tower("pads", seed=seed)) <= SETTLE_S


def test_earlier_brick_heights_and_pad_damping_settle_too_slowly(monkeypatch):
    """The other side of `SETTLE_S`: +-0.4 mm heights with critically damped pads rock for 1.88 s (seed 0)."""
    monkeypatch.setattr(jenga, "HEIGHT_TOLERANCE_M", 4e-4)
    monkeypatch.setattr(jenga, "PAD_DAMPRATIO", 1.0)
    assert asleep_after_s(tower("pads", seed=0)) > SETTLE_S


@pytest.mark.slow  # ~5-15 s per seed (asleep after ~0.4 s)
@FEW
@given(seed=SEEDS)
def test_tower_stands_60_s_untouched(seed):
    scene = tower("pads", seed=seed)
    settle(scene, 1.0)
    start = scene.object_positions()
    settle(scene, 60.0)
    moved = np.linalg.norm(scene.object_positions() - start, axis=1)
    assert moved.max() <= STAND_TOLERANCE_M


def test_awake_tower_stands_5_s():
    assert awake_drift_m(tower("pads", AWAKE)) <= AWAKE_STAND_TOLERANCE_M


@pytest.mark.slow  # ~5 s of awake tower per seed
@FEW
@given(seed=SEEDS)
def test_awake_tower_stands_5_s_any_seed(seed):
    assert awake_drift_m(tower("pads", AWAKE, seed=seed)) <= AWAKE_STAND_TOLERANCE_M


def test_awake_tower_on_soft_pads_walks_past_the_tolerance():
    """The other side of `AWAKE_STAND_TOLERANCE_M` (and of the 60 s stand's 3 mm): already within 2 s."""
    scene = tower("pads", AWAKE)
    soften_pads_to_mujoco_default(scene)
    assert awake_drift_m(scene, seconds=2.0) > STAND_TOLERANCE_M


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


@pytest.mark.slow  # two more pushes
def test_first_pad_model_pushes_the_brick_off_the_box_path(monkeypatch):
    """The other side of `PATH_TOLERANCE_M`: the first pads (0.5 mm, solimp 0.99-0.999, critically damped,
    +-0.4 mm brick heights; the box reference with the same heights) leave the box path by ~11 mm."""
    for name, value in (
        ("HEIGHT_TOLERANCE_M", 4e-4),
        ("PAD_PROTRUSION_M", 5e-4),
        ("PAD_SOLIMP", (0.99, 0.999, 0.001, 0.5, 2.0)),
        ("PAD_DAMPRATIO", 1.0),
    ):
        monkeypatch.setattr(jenga, name, value)
    pads, _, _ = push_path("pads")
    box, _, _ = push_path("box")
    assert np.linalg.norm(pads - box, axis=1).max() > PATH_TOLERANCE_M
