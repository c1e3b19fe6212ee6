"""Cup contacts (issue 18): stiff wall contacts keep a squeezing fist at the outer wall, so a crush stays cheap,
and the stiffness leaves nests and pyramids standing still for seconds with nothing asleep."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from spd_sim import SceneConfig
from spd_sim._assets import cups
from spd_sim._bench import crush_trajectory
from spd_sim._physics import DEFAULT_PHYSICS
from spd_sim._tasks import build_scene

AWAKE = SceneConfig(physics=dataclasses.replace(DEFAULT_PHYSICS, sleep=False))
MAX_MEAN_CRUSH_CONTACTS = 50
"""`spd bench sim`'s crush on the nests, mean contacts: 72 / 103 (seeds 0 / 1) with MuJoCo's default contact
softness, 43 / 46 with stiff walls."""


def _mean_crush_contacts(seed: int, seconds: float = 3.0) -> float:
    scene = build_scene("cups", seed=seed, options={})
    counts = []
    for command in crush_trajectory(scene, seconds):
        scene.step(command)
        counts.append(scene.data.ncon)
    return float(np.mean(counts))


def test_every_cup_wall_has_the_stiff_contact_that_wins_over_the_robots():
    scene = build_scene("cups", seed=0, options={})
    m = scene.model
    ids = [g for g in range(m.ngeom) if "_wall_" in m.geom(g).name]
    assert len(ids) == cups.N_CUPS * cups.WALL_SEGMENTS
    np.testing.assert_allclose(
        m.geom_solref[ids], [[cups.CONTACT_TIMECONST_S, cups.CONTACT_DAMPRATIO]] * len(ids)
    )
    assert np.all(m.geom_solmix[ids] == cups.CONTACT_SOLMIX)
    assert 2 * m.opt.timestep <= cups.CONTACT_TIMECONST_S  # MuJoCo's stability floor for solref


@pytest.mark.parametrize("seed", [0, 1])
def test_a_fist_crushing_the_nests_stops_at_the_outer_walls(seed):
    assert _mean_crush_contacts(seed) < MAX_MEAN_CRUSH_CONTACTS


@pytest.mark.parametrize("options", [{}, {"stacks": [6]}, {"layout": "pyramid"}])
def test_nests_and_pyramids_stand_still_for_five_seconds_awake(options):
    scene = build_scene("cups", seed=4, options=options, config=AWAKE)
    for _ in range(30):  # settle 0.5 s
        scene.step()
    start = scene.object_positions()
    for _ in range(300):  # 5 s, nothing asleep
        scene.step()
    drift_m = np.linalg.norm(scene.object_positions() - start, axis=1)
    assert drift_m.max() < 1e-3, drift_m
