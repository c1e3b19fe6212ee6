"""The bottles operator script: one recorded episode that puts a bottle in the bin (rubric `bottles_in_bin`)."""

from __future__ import annotations

import numpy as np

from spd_vr._scripted.bottles import choose_bottle, clamp_rotation, hand_footprints_xy

SEED = 2
"""A placement where the clamp lifts a flask over the bin's rim and drops it in (seeds 0-19: see apps/README)."""


def test_the_bottle_clamp_puts_a_bottle_in_the_bin_and_records_a_valid_episode(tmp_path):
    from spd_data import read_sim_episode, validate_episode
    from spd_vr._scripted import run_scripted_episode

    result = run_scripted_episode("bottles_toss_in_bin", SEED, tmp_path)
    assert result.score >= 1, result
    assert result.success
    summary = validate_episode(result.path)
    assert summary.kind == "sim"
    ep = read_sim_episode(result.path)
    assert ep.n_ticks == result.n_ticks
    # Both hands held the bottle at some point (the clamp), as recorded per tick.
    assert np.asarray(ep.contact).any(axis=0).all()


def test_clamp_orientations_face_the_palms_at_each_other():
    R_left, R_right = clamp_rotation("left", 0.5), clamp_rotation("right", 1.2)
    for R in (R_left, R_right):
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) > 0
    np.testing.assert_allclose(R_left[:, 0], [0.0, -1.0, 0.0], atol=1e-12)  # volar axes, towards each other
    np.testing.assert_allclose(R_right[:, 0], [0.0, 1.0, 0.0], atol=1e-12)
    assert R_left[2, 2] < 0 and R_right[2, 2] < R_left[2, 2]  # fingers tilted down, the right hand more


def test_hand_footprints_lie_on_either_side_of_the_bottle():
    boxes = hand_footprints_xy(np.array([0.3, 0.0]), 0.03, approach_m=0.07)
    assert boxes["left"][2] > 0.03 and boxes["right"][3] < -0.03
    assert boxes["left"][0] < 0.3 < boxes["left"][1]


def test_the_chosen_bottle_has_no_neighbour_in_the_hands_way_when_one_is_free():
    from spd_sim import tasks
    from spd_vr._scripted.operator import Operator

    scene, _ = tasks.reset_task("bottles_toss_in_bin", seed=SEED)
    op = Operator(scene, np.random.default_rng(0))
    name = choose_bottle(op)
    v = scene.sample.values
    p = op.body_pose(name)[0][:2]
    for box in hand_footprints_xy(p, float(v[f"{name}/radius_m"]), 0.07).values():
        for o in scene.objects:
            if o.body.startswith("bottle_") and o.body != name:
                q = op.body_pose(o.body)[0][:2]
                nearest = np.clip(q, box[[0, 2]], box[[1, 3]])
                assert np.linalg.norm(q - nearest) >= float(v[f"{o.body}/radius_m"])


def test_choose_bottle_skips_tried_bottles_and_runs_out():
    from spd_sim import tasks
    from spd_vr._scripted.bottles import standing
    from spd_vr._scripted.operator import Operator

    scene, _ = tasks.reset_task("bottles_toss_in_bin", seed=SEED)
    op = Operator(scene, np.random.default_rng(0))
    names = [o.body for o in scene.objects if o.body.startswith("bottle_")]
    assert all(standing(op, n) for n in names)
    tried: tuple[str, ...] = ()
    for _ in names:
        name = choose_bottle(op, exclude=tried)
        assert name in names and name not in tried
        tried += (name,)
    assert choose_bottle(op, exclude=tried) is None
